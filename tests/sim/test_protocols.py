"""protocol_decomposition / protocol_aggregate: what each protocol reads from the simulation config."""

from __future__ import annotations

from dexgys.sim.config import load_sim_config
from dexgys.sim.protocols import PROTOCOLS, protocol_aggregate, protocol_decomposition


def test_decomposition_per_protocol_and_override() -> None:
    cfg = load_sim_config(None)
    assert protocol_decomposition("dgb-fc", cfg) == cfg.dgb_fc.decomposition
    assert protocol_decomposition("dgn-gravity6", cfg) == cfg.dgn_gravity6.decomposition
    assert protocol_decomposition("dexgys-fc", cfg) == cfg.object.decomposition
    assert all(protocol_decomposition(p, cfg, "hull") == "hull" for p in PROTOCOLS)


def test_aggregate_of_the_gravity6_protocols_only() -> None:
    cfg = load_sim_config(None)
    assert protocol_aggregate("dgn-gravity6", cfg) == cfg.dgn_gravity6.aggregate
    assert protocol_aggregate("dexgys-gravity6", cfg) == cfg.dexgys_gravity6.aggregate
    assert protocol_aggregate("dgb-fc", cfg) is None and protocol_aggregate("dexgys-fc", cfg) is None
