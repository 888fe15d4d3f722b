/**:
  ros__parameters:
    steering:
      lag_s: 1.0e-300
