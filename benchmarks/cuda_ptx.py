"""Whether a change leaves the CUDA kernels as they were: each kernel's PTX, written without a GPU.

    python benchmarks/cuda_ptx.py dump FILE [--arch 90]    # with the zfwarp to be compared installed
    python benchmarks/cuda_ptx.py compare OLD NEW

``dump`` writes every CUDA entry function of the modules of ``zfwarp.kernels`` (each overload, for
sm_ARCH; Warp's ``compile_aot_module`` needs no device) as JSON, ``module:function`` -> its PTX.
Warp names a function by a hash of the kernel's code and argument types, so an unchanged kernel
keeps its name. Before they are compared, the PTX text drops what a module's other functions move:
the numbers of the branch labels (``$L__BB<function's place in the module>_<block>``), comments and
blank lines, and a module's shared variable that the compiler declares inside the first function
that names it ("demoted variable").

``compare`` lists OLD's functions that NEW changed or does not have and NEW's new ones; it exits 0
when every function of OLD is in NEW unchanged, else 1.
"""

from __future__ import annotations

import argparse
import importlib
import json
import pkgutil
import re
import sys
import tempfile
from pathlib import Path

ENTRY = re.compile(r"^\.visible \.entry (\w+)\(", re.M)
LABEL = re.compile(r"\$L__BB\d+_")


def normalized(function: str) -> str:
    """One function's PTX without what its place in the module sets (the module docstring)."""
    lines, demoted = [], False
    for line in function.splitlines():
        text = line.strip()
        if text == "// demoted variable":
            demoted = True
            continue
        if demoted:
            demoted = False
            if text.startswith(".shared"):
                continue
        if not text or text.startswith("//"):
            continue
        lines.append(LABEL.sub("$L__BB_", line.rstrip()))
    return "\n".join(lines).strip()


def entry_functions(ptx: str) -> dict[str, str]:
    """Each ``.entry`` function of a PTX module, from its header to its closing brace, normalized."""
    out = {}
    for match in ENTRY.finditer(ptx):
        end = ptx.find("\n}\n", match.start())
        out[match.group(1)] = normalized(ptx[match.start(): len(ptx) if end < 0 else end + 2])
    return out


def dump(path: Path, arch: int) -> int:
    import warp as wp

    import zfwarp.kernels

    wp.config.quiet = True
    wp.init()
    functions = {}
    with tempfile.TemporaryDirectory() as where:
        for info in pkgutil.iter_modules(zfwarp.kernels.__path__):
            module = importlib.import_module(f"zfwarp.kernels.{info.name}")
            if not any(isinstance(v, wp.Kernel) for v in vars(module).values()):
                continue
            for ptx in wp.compile_aot_module(module, arch=arch, module_dir=where, use_ptx=True):
                text = Path(ptx).read_text(errors="replace").replace("\0", "")
                functions.update({f"{info.name}:{name}": body for name, body in entry_functions(text).items()})
    path.write_text(json.dumps(functions, indent=0, sort_keys=True) + "\n")
    print(f"{len(functions)} CUDA functions (sm_{arch}) written to {path}")
    return 0


def compare(old: dict[str, str], new: dict[str, str]) -> tuple[list[str], list[str], list[str]]:
    """OLD's functions that NEW changed, those it lacks, and NEW's added ones."""
    changed = sorted(name for name in old if name in new and old[name] != new[name])
    missing = sorted(name for name in old if name not in new)
    added = sorted(name for name in new if name not in old)
    return changed, missing, added


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    write = commands.add_parser("dump", help="write the installed zfwarp's CUDA functions")
    write.add_argument("file", type=Path)
    write.add_argument("--arch", type=int, default=90)
    check = commands.add_parser("compare", help="compare two dumps")
    check.add_argument("old", type=Path)
    check.add_argument("new", type=Path)
    args = parser.parse_args(argv)
    if args.command == "dump":
        return dump(args.file, args.arch)
    dumps = []
    for path in (args.old, args.new):
        try:
            dumps.append(json.loads(path.read_text()))
        except (OSError, ValueError) as err:
            parser.error(f"{path}: not a dump of this script ({err})")
    changed, missing, added = compare(*dumps)
    for label, names in (("changed", changed), ("missing", missing), ("added", added)):
        for name in names:
            print(f"{label:8s} {name}")
    same = len(dumps[0]) - len(changed) - len(missing)
    print(f"{same} of {len(dumps[0])} functions unchanged, {len(changed)} changed, {len(missing)} missing, "
          f"{len(added)} added")
    return 0 if not changed and not missing else 1


if __name__ == "__main__":
    sys.exit(main())
