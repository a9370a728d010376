"""dea_mjx/programs.py: programs compiled ahead of time, in the background too, with their
cache hits seen per thread."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dea_mjx.programs import Programs, enable_cache


def test_a_program_compiled_in_the_background_computes_the_same_and_sees_its_cache_hit(tmp_path):
    enable_cache(str(tmp_path / "cache"))
    fn = lambda state, x: {"y": state["w"] @ x + 1.0}  # noqa: E731
    state = {"w": jnp.arange(6.0).reshape(2, 3)}
    shapes = jax.tree.map(lambda a: jax.ShapeDtypeStruct(a.shape, a.dtype), state)
    x = jnp.ones(3)
    try:
        for run in ("cold", "warm"):  # the warm one reads what the cold one stored
            programs = Programs(lowered=tmp_path / "cache" / "lowered", fingerprint="test")
            program = programs.in_background("evaluate", fn, shapes, x)  # shapes: no buffers needed
            np.testing.assert_allclose(program(state, x)["y"], [4.0, 13.0])
            record = programs.summary()["programs"]["evaluate"]
            assert record["background"] and "compile_s" in record
            assert record["cache_hit"] == (run == "warm") and record["lowered_from_cache"] == (run == "warm")
    finally:
        enable_cache("on")  # back to the test session's shared cache


def test_a_background_compile_that_fails_fails_its_call_not_the_summary():
    def broken(x):
        raise ValueError("no such program")

    programs = Programs()
    program = programs.in_background("evaluate", broken, jnp.ones(3))
    assert "evaluate" not in programs.summary()["programs"]  # the summary comes, without it
    with pytest.raises(ValueError, match="no such program"):
        program(jnp.ones(3))


@pytest.mark.parametrize("exported", [False, True])
def test_the_status_says_compiling_only_while_a_program_compiles(tmp_path, exported):
    """A chunk compiled at its first call (a resumed run's first chunk runs for minutes) then
    runs under the status it found, not under "compiling the step program"."""
    from dea_mjx.logger import MetricsLogger

    logger = MetricsLogger(tmp_path, total_steps=10, seeds=1, progress=False)
    traced_under = []

    def step(x):
        traced_under.append(logger.what)  # tracing is part of the compile
        return x + 1

    programs = Programs(compiling=lambda name: logger.doing(f"compiling the {name} program"),
                        lowered=tmp_path / "lowered" if exported else None,
                        fingerprint="test" if exported else None)
    program = programs.lazy_flat("step", step) if exported else programs.lazy("step", jax.jit(step))
    logger.status("training")
    np.testing.assert_allclose(program(jnp.ones(3)), 2.0)
    try:
        assert traced_under == ["compiling the step program"] and logger.what == "training"
    finally:
        logger.close()
