# One labelled value of a diagnostic status.

string key   # the label
string value # the value, as text
