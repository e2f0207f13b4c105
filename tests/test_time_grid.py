"""Outputs land on the ``time.output`` grid, however many steps accumulate round-off."""
import numpy as np
import pytest

from tts_petsc import simulate
from scenes import make_scene


@pytest.mark.parametrize("dt, output, end", [(0.1, 0.1, 3.0), (0.01, 0.1, 3.0), (0.3, 0.9, 9.0)])
def test_every_output_time_is_on_the_grid(dt, output, end):
    result = simulate(make_scene(time={"end": end, "dt": dt, "output": output}, climbers=[]))
    expected = np.arange(round(end / output) + 1) * output
    assert len(result.times) == len(expected)
    np.testing.assert_allclose(result.times, expected, rtol=0, atol=1e-9 * end)
    assert result.steps == round(end / dt)


def test_output_rule_keeps_the_grid_over_many_steps():
    """The time a TS reports after n steps of dt is a sum carrying n roundings (after ~13,000
    steps of 0.1 s it is 1e-10 s short); a rule comparing it with the output time to a relative
    1e-9 of dt puts that output one step late.  Every output must stay on its step."""
    from tts_petsc.run_state import output_due
    for dt, output in ((0.1, 0.5), (0.01, 0.1), (0.02, 1.0)):
        every = round(output / dt)
        t, outputs, late = 0.0, 1, []
        for k in range(1, 20001):
            t += dt
            if output_due(t, outputs * output, dt):
                if k % every:
                    late.append(k)
                outputs += 1
        assert not late and outputs == 20000 // every + 1, (dt, output, late[:3])
