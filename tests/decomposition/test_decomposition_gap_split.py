"""The gap split by layer (decomposition.reference.gap_split) on hand-worked toy_fdm end states."""

from __future__ import annotations

import math

import numpy as np
import pytest

from decomposition.reference.gap_split import RUNGS, EndState, floored_log_utility, split_gap
from experiments.gap_split import main as gap_split_main
from swarm_env import scenarios
from swarm_env.network.channels import scenario_sub_bands
from swarm_env.network.routing import paths_next_hop

MERGED = ((0, 2, 4), (1, 2, 4))  # A and B both through C to E
# C's one radio carries both sessions at the 250 kbit/s raw rate of a clean link: 125 kbit/s each
MERGED_OPTIMUM = 2.0 * math.log(125.0)


@pytest.fixture(scope="module")
def toy():
    return scenarios.get("toy_fdm")


def _end(toy, paths, power_dbm=10.0):
    bands = scenario_sub_bands(toy, paths_next_hop(paths, toy.num_nodes))
    return EndState(paths=paths, sub_band=tuple(int(b) for b in bands), tx_power_dbm=(power_dbm,) * toy.num_nodes)


def test_the_exact_best_rates_of_the_merged_routes_are_half_the_relays_radio_each(toy):
    split = split_gap(toy, 0, _end(toy, MERGED), run_utility=0.0, reference_utility=MERGED_OPTIMUM)
    assert split.utility["rates"] == pytest.approx(MERGED_OPTIMUM, abs=0.01)
    assert split.parts["rates"] == pytest.approx(MERGED_OPTIMUM, abs=0.01)
    assert abs(split.parts["powers"]) < 0.01 and abs(split.parts["bands"]) < 0.01
    assert sum(split.parts.values()) == pytest.approx(MERGED_OPTIMUM - 0.0)
    assert split.delta(2) == pytest.approx(math.exp(MERGED_OPTIMUM / 2) - 1.0)


def test_a_broken_route_leaves_the_whole_gap_to_the_routes(toy):
    end = EndState(paths=(MERGED[0], None), sub_band=(0,) * 5, tx_power_dbm=(10.0,) * 5)
    split = split_gap(toy, 0, end, run_utility=-3.0, reference_utility=MERGED_OPTIMUM)
    assert split.parts["rates"] == split.parts["powers"] == split.parts["bands"] == 0.0
    assert split.parts["routes"] == pytest.approx(MERGED_OPTIMUM + 3.0)


def test_each_rung_is_at_least_the_one_before_and_the_run_better_than_its_end_state_stays(toy):
    # the run measured more than its end state delivers (it changed configuration in the window)
    split = split_gap(toy, 0, _end(toy, MERGED, power_dbm=-20.0), run_utility=MERGED_OPTIMUM + 1.0,
                      reference_utility=MERGED_OPTIMUM)
    values = [split.utility[r] for r in RUNGS]
    assert values == sorted(values)
    assert all(v == pytest.approx(MERGED_OPTIMUM + 1.0) for v in values)


def test_the_floor_counts_a_starved_session_as_ln_of_a_thousandth():
    assert floored_log_utility([0.0, 125_000.0]) == pytest.approx(math.log(0.001) + math.log(125.0))


def test_end_state_of_the_wrong_size_is_named(toy):
    with pytest.raises(ValueError, match="end state: got 2 bands"):
        split_gap(toy, 0, EndState(paths=MERGED, sub_band=(0, 0), tx_power_dbm=(10.0,) * 5), 0.0, 1.0)


@pytest.mark.parametrize(("argv", "field"), [
    (["--scheme", "nope"], "--scheme"),
    (["--scenarios", "s3"], "not in the FDM world"),
    (["--seeds", "0"], "--seeds"),
])
def test_bad_arguments_name_the_field(argv, field, capsys):
    with pytest.raises(SystemExit) as exc:
        gap_split_main(argv)
    assert exc.value.code == 2
    assert field in capsys.readouterr().err


def test_the_merged_optimum_is_what_stepping_it_delivers(toy):
    """Independent of the search: step the merged routes at p_max with 125 kbit/s sources."""
    from decomposition.reference.true_world import Configuration, step_configuration

    end = _end(toy, MERGED)
    config = Configuration(paths=MERGED, sub_band=end.sub_band, tx_power_dbm=end.tx_power_dbm,
                           rate_bps=(125_000.0, 125_000.0))
    stepped = step_configuration(toy, config, 0)
    np.testing.assert_allclose(stepped, [125_000.0, 125_000.0], rtol=1e-3)
