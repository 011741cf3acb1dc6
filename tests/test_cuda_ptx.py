"""benchmarks/cuda_ptx.py: a CUDA function's PTX compared apart from what its place in the module sets."""

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SPEC = importlib.util.spec_from_file_location("cuda_ptx", ROOT / "benchmarks/cuda_ptx.py")
cuda_ptx = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(cuda_ptx)


def module(first: str, body: str, index: int, demoted: bool) -> str:
    """A PTX module of a function ``first`` placed before ``k_abc`` (whose body is ``body``), its labels
    numbered by its place ``index``; with ``demoted``, the module's shared variable declared in it."""
    shared = "\t// demoted variable\n\t.shared .align 4 .b8 smem_base[1024];\n" if demoted else ""
    other = f".visible .entry {first}(\n)\n{{\n\tret;\n}}\n\n" if first else ""
    return (f".version 9.4\n.target sm_90\n\n{other}\t// .globl\tk_abc\n"
            f".visible .entry k_abc(\n\t.param .u32 k_abc_param_0\n)\n{{\n{shared}\t.reg .pred \t%p<2>;\n\n"
            f"\t@%p1 bra \t$L__BB{index}_2;\n{body}\n$L__BB{index}_2:\n\tret;\n}}\n")


def test_a_function_moved_in_its_module_is_unchanged_and_a_changed_instruction_is_found():
    alone = cuda_ptx.entry_functions(module("", "\tadd.s32 \t%r1, %r1, 1;", 0, demoted=True))
    moved = cuda_ptx.entry_functions(module("k_new", "\tadd.s32 \t%r1, %r1, 1;", 1, demoted=False))
    edited = cuda_ptx.entry_functions(module("k_new", "\tadd.s32 \t%r1, %r1, 2;", 1, demoted=False))
    assert set(moved) == {"k_new", "k_abc"}
    assert cuda_ptx.compare(alone, moved) == ([], [], ["k_new"])
    assert cuda_ptx.compare(alone, edited) == (["k_abc"], [], ["k_new"])
    assert cuda_ptx.compare(moved, alone) == ([], ["k_new"], [])


def test_compare_exits_1_on_a_change_and_names_a_bad_dump_in_one_line(tmp_path):
    old, new, bad = tmp_path / "old.json", tmp_path / "new.json", tmp_path / "bad.json"
    old.write_text(json.dumps({"m:k": "add 1"}))
    new.write_text(json.dumps({"m:k": "add 2"}))
    bad.write_text("not json")
    script = str(ROOT / "benchmarks/cuda_ptx.py")
    same = subprocess.run([sys.executable, script, "compare", str(old), str(old)], capture_output=True, text=True)
    assert same.returncode == 0 and "1 of 1 functions unchanged" in same.stdout
    changed = subprocess.run([sys.executable, script, "compare", str(old), str(new)], capture_output=True, text=True)
    assert changed.returncode == 1 and "changed  m:k" in changed.stdout
    broken = subprocess.run([sys.executable, script, "compare", str(old), str(bad)], capture_output=True, text=True)
    assert broken.returncode == 2 and "bad.json" in broken.stderr and "Traceback" not in broken.stderr
