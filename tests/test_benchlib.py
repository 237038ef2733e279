"""scripts/benchlib.py: the machine description every benchmark prints beside its figures."""

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent.parent / "scripts"))
from benchlib import machine_info, print_result  # noqa: E402

X86 = """processor\t: 0
vendor_id\t: AuthenticAMD
model name\t: AMD EPYC 7B13
flags\t\t: fpu sse sse2 avx avx2 fma
processor\t: 1
model name\t: AMD EPYC 7B13
flags\t\t: fpu sse sse2 avx avx2 fma
"""


def test_machine_info_reads_the_model_and_the_widest_simd_extension():
    info = machine_info(X86)
    assert info["cpu"] == "AMD EPYC 7B13"
    assert info["simd"] == "avx2"
    assert machine_info(X86.replace("avx2", "avx2 avx512f avx512bw"))["simd"] == "avx512f"
    assert machine_info(X86.replace(" avx avx2", ""))["simd"] is None


def test_machine_info_reads_arm_features_and_survives_no_cpuinfo():
    arm = "processor\t: 0\nFeatures\t: fp asimd evtstrm aes\nCPU part\t: 0xd0c\n"
    assert machine_info(arm)["simd"] == "asimd"
    info = machine_info("")
    assert info["simd"] is None
    assert isinstance(info["cpu"], str)


def test_print_result_is_one_json_line_with_the_machine(capsys):
    print_result({"steps_per_s": 7.5})
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 1
    result = json.loads(lines[0])
    assert result["steps_per_s"] == 7.5
    assert set(result["machine"]) == {"cpu", "cores", "simd", "arch", "torch", "python"}
    assert result["machine"]["torch"] is not None  # the test environment has torch
