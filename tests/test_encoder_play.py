"""The encoder play (``ControllerConfig.encoder_play``): a flickering count at rest moves nothing,
a moving reading passes unchanged."""

import numpy as np
import pytest

from ropod.config import parse_setup
from ropod.control import CompliantController, ControllerConfig
from ropod.params import TABLE_I, ParameterError
from ropod.plant.sensors import DEFAULT_RESOLUTION, Encoders
from ropod.sim import operator as op
from ropod.sim.closed_loop import simulate

Q = np.array(DEFAULT_RESOLUTION)  # one count (m, m, rad)
PLAY = tuple(4.0 * Q)             # 4 counts: +-2 counts about the held position


def updates(config, positions, dt=1e-3):
    """The commanded wrench (N, N, N m) of each period for encoder readings ``positions`` (n, 3)."""
    c = CompliantController(config)
    c.activate()
    return np.array([c.update(k * dt, x).copy() for k, x in enumerate(positions)])


def test_a_count_flickering_at_an_edge_commands_nothing_with_the_play():
    # the reading of a base at rest on a count edge alternates n, n+1 (and n-1): without the
    # play every flip is a velocity of one count per period, 0.046 m/s, that the laws act on;
    # inside the play the position the laws see does not move, so the wrench is exactly zero
    rng = np.random.default_rng(4)
    positions = rng.integers(-1, 2, size=(2000, 3)) * Q
    for law in ("impedance", "admittance", "force-feedback"):
        without = updates(ControllerConfig(law=law, encoder_play=0.0), positions)
        played = updates(ControllerConfig(law=law, encoder_play=PLAY), positions)
        assert np.abs(without).max() > 0.1, law  # the flicker does reach the motors without it
        assert np.all(played == 0.0), law


def test_a_moving_reading_passes_unchanged_half_the_width_behind():
    # a base moving at about 0.3 m/s, 0.2 m/s, 0.5 rad/s (a sine on top reverses no axis) read
    # through quantised encoders: once the play has taken up its half width (2 counts, 0.3 ms
    # on x), the position the laws see is the reading less 2 counts, so every later difference
    # is the one without the play. What differs is the start: the first periods' velocity
    # (0.12 N in the wrench at 50 ms), which the observer forgets; its slowest mode, the 1 Hz
    # Q, leaves at most 0.12 N exp(-2 pi 1 Hz 1.95 s) = 6e-7 N after 2 s. (Impedance and
    # force feedback: the admittance law's position loop has no plant to close it here.)
    t = np.arange(3000) * 1e-3
    true = np.outer(t, [0.3, -0.2, 0.5]) + np.outer(np.sin(3 * t), [0.05, 0.05, 0.1])
    positions = np.round(true / Q) * Q
    later = t >= 2.0
    for law in ("impedance", "force-feedback"):
        # no fade or sustain rule: the laws act throughout
        without = updates(ControllerConfig(law=law, encoder_play=0.0).without_safety(), positions)
        played = updates(ControllerConfig(law=law, encoder_play=PLAY).without_safety(), positions)
        assert np.abs(without[later]).max() > 1.0, law
        np.testing.assert_allclose(played[later], without[later], rtol=0.0, atol=1e-6, err_msg=law)


@pytest.mark.parametrize("law", ["impedance", "force-feedback"])
def test_the_play_quiets_the_simulated_base_at_rest_under_half_a_count_of_noise(law):
    # Quiet at rest (docs/safety.md): 10 s untouched on the Table I base, half a count of
    # Gaussian position noise before the default quantisation (the ``ropod simulate`` encoders),
    # RMS of the commanded wrench over the last 8 s: <= 1 N on x, y and <= 0.1 N m on yaw.
    # Without the play the impedance law's yaw is 0.89 N m (measured), so the test can fail.
    encoders = Encoders(noise_std=tuple(0.5 * Q), seed=1)
    rms = {}
    for name, play in (("without", 0.0), ("with", PLAY)):
        r = simulate(TABLE_I.value, op.Operator(), 10.0, ControllerConfig(law=law, encoder_play=play),
                     encoders=encoders)
        rms[name] = np.sqrt(np.mean(r.force[r.timepts >= 2.0] ** 2, axis=0))
    assert np.all(rms["with"] <= (1.0, 1.0, 0.1)), rms
    assert np.all(rms["with"] <= rms["without"]), rms


def test_the_default_play_is_four_counts_of_the_default_encoders():
    # the default config's play: 4 counts (+-2 about the held position), in the units of the
    # default encoders (8192 counts per wheel turn); a play that did not match the encoders
    # would quiet nothing (narrower than the flicker) or hide real motion (wider)
    from ropod.control.config import DEFAULT_ENCODER_PLAY
    np.testing.assert_allclose(DEFAULT_ENCODER_PLAY, PLAY, rtol=1e-12)
    np.testing.assert_allclose(tuple(ControllerConfig().encoder_play), PLAY, rtol=1e-12)
    assert tuple(parse_setup({}).controller.encoder_play) == tuple(ControllerConfig().encoder_play)


def test_the_play_loads_from_a_config_and_is_validated_where_it_enters():
    setup = parse_setup({"encoder_play": [1e-4, 1e-4, 5e-4]})
    assert tuple(setup.controller.encoder_play) == (1e-4, 1e-4, 5e-4)
    with pytest.raises(ParameterError, match="encoder_play"):
        parse_setup({"encoder_play": -1e-4})
    with pytest.raises(ParameterError, match="encoder_play"):
        ControllerConfig(encoder_play=(1e-4, float("nan"), 0.0))


def test_the_encoder_jump_test_allows_the_half_play_the_position_lags():
    # The laws' position trails a moving reading by half the play (2 counts on x, 0.092 mm), so
    # a reading at the largest speed (5 m/s on x: 5 mm per period) is up to 5 mm + 2 counts from
    # the last position the laws used: a move of that is no jump, one count more is. (Before the
    # bound carried the half play, a base at 4.91 m/s or more through the play read as a jump.)
    from ropod.control.faults import Fault
    config = ControllerConfig(encoder_play=PLAY)
    step = config.max_speed.x * config.dt
    for extra, fault in ((0.0, Fault.NONE), (Q[0], Fault.ENCODER_JUMP)):
        c = CompliantController(config)
        c.activate()
        x = np.zeros(3)
        c.update(0.0, x)
        x[0] = step  # the first move takes up the play: the laws' position is the reading - half
        c.update(config.dt, x)
        # the next reading is step + half from the laws' position, the bound (a hair below it:
        # the rounding of dt), or one count more
        x[0] += step + extra - 1e-9 * step
        c.update(2 * config.dt, x)
        assert c.fault == fault, (extra, c.fault, c.reason)
