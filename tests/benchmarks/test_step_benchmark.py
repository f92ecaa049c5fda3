"""benchmarks/step.py: the FLOP count and the rates by hand; the script end to end (slow)."""

from __future__ import annotations

import re

import pytest
import torch
from bench_loader import load_benchmark

sb = load_benchmark("step")


def test_count_flops_of_a_matrix_product_and_a_linear_layer_forward_and_backward() -> None:
    a, b = torch.rand(2, 3), torch.rand(3, 4)
    assert sb.count_flops(lambda: torch.mm(a, b)) == 2 * 2 * 3 * 4
    layer = torch.nn.Linear(5, 7, bias=False)
    x = torch.rand(6, 5, requires_grad=True)
    # forward 2*6*5*7; backward: the input's and the weight's gradients, one product each of the same size
    assert sb.count_flops(lambda: layer(x).sum().backward()) == 3 * (2 * 6 * 5 * 7)


def test_matmul_timer_is_the_product_and_counts_2n3() -> None:
    fn, flops = sb.matmul_timer(4, seed=1)
    assert flops == 128 == sb.count_flops(fn)
    assert fn().shape == (4, 4)


def test_rates_by_hand() -> None:
    # 12.9 GFLOP in 0.25 s (networks) and 0.5 s (full step); 2 GFLOP in 0.02 s: 100 GFLOP/s
    r = sb.rates(12_900_000_000, full=0.5, nets=0.25, matmul_flops=2_000_000_000, matmul=0.02)
    assert r == pytest.approx(
        {
            "networks": 51.6,
            "full step": 25.8,
            "matmul": 100.0,
            "networks / matmul": 0.516,
            "full step / matmul": 0.258,
        }
    )
    with pytest.raises(ValueError, match="nets=0"):
        sb.rates(1, full=1.0, nets=0, matmul_flops=1, matmul=1.0)


@pytest.mark.slow
def test_the_script_prints_flops_and_rates_consistent_with_its_table(capsys: pytest.CaptureFixture) -> None:
    assert sb.main(["--preset", "smoke", "--threads", "1", "--repeats", "1", "--clock", "cpu"]) == 0
    out = capsys.readouterr().out
    ms = {k: float(v) for k, v in re.findall(r"^\| ([^|]+?) \| ([\d.]+) \|$", out, re.M)}
    gflop, nets, mm = map(
        float, re.search(r"([\d.]+) GFLOP; networks ([\d.]+) GFLOP/s.*matmul ([\d.]+) GFLOP/s", out).groups()
    )
    assert gflop > 0
    assert nets == pytest.approx(gflop / (ms["networks alone"] / 1000), rel=0.05, abs=0.1)
    assert mm == pytest.approx(2 * 1024**3 / 1e9 / (ms["1024x1024 float32 matmul"] / 1000), rel=0.05, abs=0.1)


def test_compile_without_a_compiler_says_so_and_fails(monkeypatch, capsys) -> None:
    def no_compiler(*args, **kwargs):
        raise RuntimeError("InvalidCxxCompiler: No working C++ compiler found")

    monkeypatch.setattr(torch, "compile", no_compiler)
    assert sb.main(["--preset", "smoke", "--threads", "1", "--repeats", "1", "--compile"]) == 1
    assert "torch.compile is unavailable here" in capsys.readouterr().out
