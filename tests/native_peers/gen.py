#!/usr/bin/python3
"""Type support glue of the native DDS peers, from the project's .msg files.

1. rosidl (ROS 2's own converter, Debian's python3-rosidl) turns every .msg into .idl, as
   colcon would. The `@verbatim` comment annotations are dropped from what fastddsgen and
   idlc read: fastddsgen 2.3 cannot parse the escaped quotes in them, idlc skips them anyway.
2. From rosidl's parse of each .idl it writes, for the C peer (Cyclone DDS, idlc's structs)
   and the C++ peer (Fast DDS, fastddsgen's classes), a JSON printer and a `path=value`
   setter per message, and the table of types: ROS name (`pkg/msg/Name`), DDS name as the
   ROS 2 middlewares register it (`pkg::msg::dds_::Name_`), type support.

Usage: gen.py OUT_DIR PKG=MSG_PACKAGE_DIR...
Writes OUT_DIR/idl/<pkg>/msg/*.idl, OUT_DIR/types_cyclone.inc, OUT_DIR/types_fastdds.inc.
"""

import pathlib
import re
import sys

from rosidl_adapter.msg import convert_msg_to_idl
from rosidl_parser import definition as d
from rosidl_parser.parser import parse_idl_file

VERBATIM = re.compile(r'@verbatim\s*\(\s*language="comment",\s*text=(?:\s*"(?:[^"\\]|\\.)*")+\s*\)\s*')
# IDL basic type -> (C type, minimum, maximum); None for non-integers.
INTS = {
    "int8": ("int8_t", "INT8_MIN", "INT8_MAX"),
    "int16": ("int16_t", "INT16_MIN", "INT16_MAX"),
    "int32": ("int32_t", "INT32_MIN", "INT32_MAX"),
    "int64": ("int64_t", "INT64_MIN", "INT64_MAX"),
    "uint8": ("uint8_t", "0", "UINT8_MAX"),
    "octet": ("uint8_t", "0", "UINT8_MAX"),
    "uint16": ("uint16_t", "0", "UINT16_MAX"),
    "uint32": ("uint32_t", "0", "UINT32_MAX"),
    "uint64": ("uint64_t", "0", "UINT64_MAX"),
}


class C:
    """idlc's C mapping: `const T *m`, `m->f`, sequences `{_maximum, _length, _buffer}`."""

    name = "cyclone"
    ptr = "*"

    def fn_type(self, nt):
        return "_".join(nt.namespaced_name())

    def c_type(self, nt):
        return self.fn_type(nt)

    def field(self, f):
        return f"m->{f}"

    def arg(self, e):
        return f"&{e}"

    def cstr(self, e):
        return e

    def set_str(self, e):
        return f"{e} = dds_string_dup(val);"

    def length(self, e):
        return f"{e}._length"

    def at(self, e, i):
        return f"{e}._buffer[{i}]"

    def push(self, e, v):
        return f"*PEER_SEQ_GROW({e}) = {v};"

    def grow(self, e):
        return f"(void)PEER_SEQ_GROW({e});"

    def include(self, nt):
        return f'#include "{"/".join(nt.namespaced_name())}.h"'

    def support(self, nt):
        return f"&{self.fn_type(nt)}_desc"

    def from_void(self, ty, const):
        return f"({const}{ty} *)s"


class Cpp(C):
    """fastddsgen's C++ mapping: `const T &m`, `m.f()`, std::string, std::vector."""

    name = "fastdds"
    ptr = "&"

    def c_type(self, nt):
        return "::".join(nt.namespaced_name())

    def field(self, f):
        return f"m.{f}()"

    def arg(self, e):
        return e

    def cstr(self, e):
        return f"{e}.c_str()"

    def set_str(self, e):
        return f"{e} = val;"

    def length(self, e):
        return f"{e}.size()"

    def at(self, e, i):
        return f"{e}[{i}]"

    def push(self, e, v):
        return f"{e}.push_back({v});"

    def grow(self, e):
        return f"{e}.emplace_back();"

    def include(self, nt):
        return f'#include "{"/".join(nt.namespaced_name())}PubSubTypes.h"'

    def support(self, nt):
        return f"[]() -> eprosima::fastdds::dds::TopicDataType * {{ return new {self.c_type(nt)}PubSubType(); }}"

    def from_void(self, ty, const):
        return f"*({const}{ty} *)s"


def json_value(lang, t, e):
    """C statements printing value `e` of IDL type `t` as JSON to `f`."""
    if isinstance(t, d.AbstractSequence):
        i = "i"
        return (
            f"fputc('[', f); for (size_t {i} = 0; {i} < (size_t){lang.length(e)}; {i}++) {{ "
            f"if ({i}) fputc(',', f); {json_value(lang, t.value_type, lang.at(e, i))} }} fputc(']', f);"
        )
    if isinstance(t, d.AbstractString):
        return f"json_s(f, {lang.cstr(e)});"
    if isinstance(t, d.NamespacedType):
        return f"json_{lang.fn_type(t)}(f, {lang.arg(e)});"
    if isinstance(t, d.BasicType):
        if t.typename == "boolean":
            return f"json_b(f, {e});"
        if t.typename in ("float", "double"):
            return f"json_d(f, {e});"
        if t.typename in INTS:
            signed = INTS[t.typename][1] != "0"
            return f"json_{'i' if signed else 'u'}(f, {e});"
    raise NotImplementedError(f"type {t} is not supported by the native peers")


def parse_scalar(t, target_stmt):
    """C statements parsing `val` as basic type `t` into a local `v`, then `target_stmt`."""
    if t.typename == "boolean":
        return f"{{ int v; if (parse_b(val, &v)) return -1; {target_stmt('v != 0')} }}"
    if t.typename in ("float", "double"):
        return f"{{ double v; if (parse_d(val, &v)) return -1; {target_stmt(f'({t.typename})v')} }}"
    ctype, lo, hi = INTS[t.typename]
    if lo == "0":
        return f"{{ unsigned long long v; if (parse_u(val, {hi}, &v)) return -1; {target_stmt(f'({ctype})v')} }}"
    return f"{{ long long v; if (parse_i(val, {lo}, {hi}, &v)) return -1; {target_stmt(f'({ctype})v')} }}"


def set_member(lang, t, name):
    """C statements of the setter for member `name` of type `t`."""
    e = lang.field(name)
    if isinstance(t, d.NamespacedType):
        return (
            f"if ((rest = peer_field(path, \"{name}\")) && *rest == '.') "
            f"return set_{lang.fn_type(t)}({lang.arg(e)}, rest + 1, val);"
        )
    head = f'if (!strcmp(path, "{name}")) '
    if isinstance(t, d.AbstractString):
        return head + f"{{ {lang.set_str(e)} return 0; }}"
    if isinstance(t, d.BasicType):
        return head + parse_scalar(t, lambda v: f"{e} = {v}; return 0;")
    if isinstance(t, d.AbstractSequence):
        vt = t.value_type
        if isinstance(vt, d.AbstractString):
            return head + f"{{ {lang.push(e, 'PEER_STR(val)')} return 0; }}"
        if isinstance(vt, d.BasicType):
            return head + parse_scalar(vt, lambda v: f"{lang.push(e, v)} return 0;")
        if isinstance(vt, d.NamespacedType):
            return (
                f"if ((rest = peer_field(path, \"{name}\")) && *rest == '[') {{ size_t i; "
                f"if (!(rest = peer_index(rest, &i)) || *rest != '.' || i > (size_t){lang.length(e)}) return -1; "
                f"if (i == (size_t){lang.length(e)}) {lang.grow(e)} "
                f"return set_{lang.fn_type(vt)}({lang.arg(lang.at(e, 'i'))}, rest + 1, val); }}"
            )
    raise NotImplementedError(f"member {name}: type {t} is not supported by the native peers")


def glue(lang, messages):
    """The glue for `lang`, #included by its peer after its `struct peer_type`."""
    out = ["/* Generated by tests/native_peers/gen.py; do not edit. */"]
    out += [lang.include(m.structure.namespaced_type) for m in messages]
    protos = []
    for m in messages:
        nt = m.structure.namespaced_type
        fn, ty = lang.fn_type(nt), lang.c_type(nt)
        protos.append(f"static void json_{fn}(FILE *f, const {ty} {lang.ptr}m);")
        protos.append(f"static int set_{fn}({ty} {lang.ptr}m, const char *path, const char *val);")
    out += protos
    for m in messages:
        nt = m.structure.namespaced_type
        fn, ty = lang.fn_type(nt), lang.c_type(nt)
        members = m.structure.members
        body = [f"static void json_{fn}(FILE *f, const {ty} {lang.ptr}m) {{"]
        for k, mem in enumerate(members):
            sep = "," if k else "{"
            body.append(f'  fputs("{sep}\\"{mem.name}\\":", f); {json_value(lang, mem.type, lang.field(mem.name))}')
        body.append("  fputc('}', f);")
        body.append("}")
        body.append(f"static int set_{fn}({ty} {lang.ptr}m, const char *path, const char *val) {{")
        body.append("  const char *rest; (void)rest; (void)val; (void)m;")
        body += [f"  {set_member(lang, mem.type, mem.name)}" for mem in members]
        body.append("  return -1;\n}")
        # The table's type-erased entry points.
        body.append(f"static void jv_{fn}(FILE *f, const void *s) {{ json_{fn}(f, {lang.from_void(ty, 'const ')}); }}")
        body.append(
            f"static int sv_{fn}(void *s, const char *p, const char *v) "
            f"{{ return set_{fn}({lang.from_void(ty, '')}, p, v); }}"
        )
        out += body
    out.append("static const struct peer_type peer_types[] = {")
    for m in messages:
        nt = m.structure.namespaced_type
        ns = nt.namespaces
        ros = "/".join([*ns, nt.name])
        dds = "::".join([*ns, "dds_", nt.name + "_"])
        fn = lang.fn_type(nt)
        out.append(f'  {{"{ros}", "{dds}", {lang.support(nt)}, jv_{fn}, sv_{fn}}},')
    out.append("};")
    return "\n".join(out) + "\n"


def main():
    out = pathlib.Path(sys.argv[1]).resolve()
    messages = []
    for arg in sys.argv[2:]:
        pkg, _, src = arg.partition("=")
        src = pathlib.Path(src).resolve()
        idl_dir = out / "idl" / pkg / "msg"
        raw_dir = out / "rosidl" / pkg / "msg"
        idl_dir.mkdir(parents=True, exist_ok=True)
        for msg in sorted((src / "msg").glob("*.msg")):
            raw = convert_msg_to_idl(src, pkg, msg.relative_to(src), raw_dir)
            messages.append(parse_idl_file(d.IdlLocator(out / "rosidl", raw.relative_to(out / "rosidl"))))
            (idl_dir / raw.name).write_text(VERBATIM.sub("", raw.read_text()))
    msgs = [m for f in messages for m in f.content.get_elements_of_type(d.Message)]
    (out / "types_cyclone.inc").write_text(glue(C(), msgs))
    (out / "types_fastdds.inc").write_text(glue(Cpp(), msgs))


if __name__ == "__main__":
    main()
