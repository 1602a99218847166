"""benchmarks/train.py's --variants: what each entry times, and the one-line error for a bad one."""

import pytest

from benchmarks import train as bench_train


def test_variant_entries_parse_to_solver_and_minibatches():
    assert bench_train.parse_variant("4:3") == bench_train.Variant(solver=(4, 3))
    assert bench_train.parse_variant("mb16") == bench_train.Variant(num_minibatches=16)
    assert bench_train.parse_variant("4:3+mb16") == bench_train.Variant((4, 3), 16)
    assert bench_train.parse_variant("bf16") == bench_train.Variant(network_dtype="bfloat16")
    assert bench_train.parse_variant("mb16+bf16+5:3") == bench_train.Variant((5, 3), 16, "bfloat16")
    assert bench_train.parse_variant("unroll4+4:3") == bench_train.Variant((4, 3), scan_unroll=4)
    # the earlier defaults beside today's (16 minibatches, Newton 4 : 3, bfloat16): 5:5, 4 minibatches, float32
    old = bench_train.parse_variant("5:5+mb4+f32")
    assert old == bench_train.Variant((5, 5), 4, "float32")
    config = bench_train.bench_config(4096, bench_train.Args(), old)
    assert (config.ppo.num_minibatches, config.ppo.network_dtype) == (4, "float32")
    assert (config.env.sim.solver_iterations, config.env.sim.ls_iterations) == (5, 5)
    default = bench_train.bench_config(16384, bench_train.Args())
    assert (default.ppo.num_minibatches, default.ppo.network_dtype) == (16, "bfloat16")
    assert (default.env.sim.solver_iterations, default.env.sim.ls_iterations) == (4, 3)


@pytest.mark.parametrize("spec", ["4", "4:0", "mb0", "mbx", "4:3+5:3", "mb4+mb8", "bf16+bf16", "bf16+f32", "unroll0", "unroll", "fast"])
def test_bad_variant_entry_is_a_one_line_error(spec):
    with pytest.raises(ValueError, match="--variants entry") as e:
        bench_train.parse_variant(spec)
    assert "\n" not in str(e.value)


def test_minibatch_count_that_does_not_divide_the_batch_stops_before_compiling(tmp_path):
    args = bench_train.Args(num_envs=(10,), variants=("mb7",), out=str(tmp_path / "t.json"))
    with pytest.raises(SystemExit, match="must be divisible"):
        bench_train.main(args)
    assert not (tmp_path / "t.json").exists()


def test_variants_at_a_size_not_run_is_refused_and_only_its_sizes_are_checked(tmp_path, monkeypatch):
    out = str(tmp_path / "t.json")
    with pytest.raises(SystemExit, match="--variants-at 32: not among --num-envs"):
        bench_train.main(bench_train.Args(num_envs=(16,), variants=("mb2",), variants_at=(32,), out=out))
    # mb7 divides 14 x 24 but not 10 x 24: only the 14-env size gets it, so the run goes ahead
    # (the timing itself stubbed: it compiles the trainer)
    monkeypatch.setattr(bench_train, "bench", lambda n, args, variant=None: {"iteration": {"seconds": 1.0}})
    got = bench_train.main(bench_train.Args(num_envs=(10, 14), variants=("mb7",), variants_at=(14,), out=out))
    assert set(got["results"]) == {"10", "14", "14@mb7"}
    with pytest.raises(SystemExit, match="10 envs"):
        bench_train.main(bench_train.Args(num_envs=(10, 14), variants=("mb7",), out=out))


def test_train_compile_adds_each_variants_flags_to_the_inherited_ones():
    from benchmarks import train_compile as tc

    base = "--xla_gpu_triton_gemm_any=true --xla_gpu_autotune_level=4"
    assert tc.compose_flags(base, "") == base
    assert tc.compose_flags(base, "xla_gpu_autotune_level=0") == "--xla_gpu_triton_gemm_any=true --xla_gpu_autotune_level=0"
    assert tc.compose_flags("", "a=1 --b=2") == "--a=1 --b=2"


def test_train_compile_reports_a_flag_xla_does_not_know_in_one_line(tmp_path, monkeypatch):
    from benchmarks import train_compile as tc

    monkeypatch.setenv("XLA_FLAGS", "")
    with pytest.raises(SystemExit, match="the probe failed under XLA_FLAGS='--xla_no_such_flag=1'") as e:
        tc.main(tc.Args(num_envs=2, calls=1, variants=("xla_no_such_flag=1",), out=str(tmp_path / "t.json")))
    assert "\n" not in str(e.value) and not (tmp_path / "t.json").exists()


def test_the_phases_are_timed_at_the_largest_size_unless_named():
    """Each size's phases cost their own compiles: by default only the largest gets them, so
    three sizes fit one 10-minute run; --phases-at names others; a variant never gets them."""
    args = bench_train.Args(num_envs=(4096, 16384, 8192))
    assert [n for n in args.num_envs if bench_train.times_phases(n, args)] == [16384]
    named = bench_train.Args(num_envs=(4096, 16384, 8192), phases_at=(4096, 8192))
    assert [n for n in named.num_envs if bench_train.times_phases(n, named)] == [4096, 8192]
    assert not bench_train.times_phases(16384, args, bench_train.parse_variant("mb4"))
