"""benchmarks/train.py's --variants: what each entry times, and the one-line error for a bad one."""

import pytest

from benchmarks import train as bench_train


def test_variant_entries_parse_to_solver_and_minibatches():
    assert bench_train.parse_variant("4:3") == bench_train.Variant(solver=(4, 3))
    assert bench_train.parse_variant("mb16") == bench_train.Variant(num_minibatches=16)
    assert bench_train.parse_variant("4:3+mb16") == bench_train.Variant((4, 3), 16)
    assert bench_train.parse_variant("bf16") == bench_train.Variant(bf16=True)
    assert bench_train.parse_variant("mb16+bf16+5:3") == bench_train.Variant((5, 3), 16, True)
    assert bench_train.parse_variant("unroll4+4:3") == bench_train.Variant((4, 3), scan_unroll=4)


@pytest.mark.parametrize("spec", ["4", "4:0", "mb0", "mbx", "4:3+5:3", "mb4+mb8", "bf16+bf16", "unroll0", "unroll", "fast"])
def test_bad_variant_entry_is_a_one_line_error(spec):
    with pytest.raises(ValueError, match="--variants entry") as e:
        bench_train.parse_variant(spec)
    assert "\n" not in str(e.value)


def test_minibatch_count_that_does_not_divide_the_batch_stops_before_compiling(tmp_path):
    args = bench_train.Args(num_envs=(10,), variants=("mb7",), out=str(tmp_path / "t.json"))
    with pytest.raises(SystemExit, match="must be divisible"):
        bench_train.main(args)
    assert not (tmp_path / "t.json").exists()
