"""Options several commands share, declared once so that their help cannot drift apart.

Each is a decorator (or makes one, where the commands word their help differently); the choices come from the
library's registries (hands, grasp tests, mesh repairs), not from lists typed out here. `--ray` is in
`cluster_options`, the settling options in `settle_options`.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from dexgys.cli.checks import SEED, FiniteRange, device_name
from dexgys.hands import available_hands
from dexgys.inference.generator import Generator
from dexgys.objects.loaders import REPAIRS
from dexgys.sim.protocols import DEFAULT_PROTOCOL, PROTOCOLS

Decorator = Callable[[Any], Any]

# The hand of every --hand option's default: DexGYSNet's Shadow Hand.
DEFAULT_HAND = "shadow"
HUMAN_HAND = "human"


def robot_hands() -> list[str]:
    """The shipped robot hands (every hand but the human one), the default first, then by name."""
    return sorted((h for h in available_hands() if h != HUMAN_HAND), key=lambda h: (h != DEFAULT_HAND, h))


# The hand of a grasps file; checked (check_hand) by the command, which may refuse the human hand with a reason.
hand_option: Decorator = click.option(
    "--hand", default=DEFAULT_HAND, show_default=True, help="Hand the dex_grasp vectors belong to."
)
# The robot hand a build or a filter works for.
robot_hand_option: Decorator = click.option(
    "--hand", type=click.Choice(robot_hands()), default=DEFAULT_HAND, show_default=True
)

# The shape folder a grasps file's objects are in.
shape_folder_option: Decorator = click.option(
    "--objects",
    "objects_dir",
    type=click.Path(exists=True, file_okay=False, path_type=Path),
    required=True,
    help="OakInk-style shape folder holding the objects (metaV2/...).",
)


def dataset_objects_option(dest: str = "objects_dir") -> Decorator:
    """--objects beside --data: the object folder of a dataset, its objects/ by default."""
    return click.option(
        "--objects",
        dest,
        type=click.Path(exists=True, file_okay=False, path_type=Path),
        default=None,
        help="OakInk-style object folder [default: DATA/objects].",
    )


def protocol_option(help: str, default: str = DEFAULT_PROTOCOL, multiple: bool = False) -> Decorator:
    """--protocol, one of the grasp tests; `multiple`: repeatable, into the `protocols` tuple."""
    if multiple:
        return click.option(
            "--protocol",
            "protocols",
            type=click.Choice(PROTOCOLS),
            multiple=True,
            default=(default,),
            show_default=True,
            help=help,
        )
    return click.option("--protocol", type=click.Choice(PROTOCOLS), default=default, show_default=True, help=help)


def _shown(default: str | None) -> bool | None:
    """show_default for an option whose default may be None (then click's own rule, as an option without it)."""
    return True if default is not None else None


def repair_option(help: str, default: str | None = "auto") -> Decorator:
    """--repair, what loading may do to a mesh (dexgys.objects.loaders.REPAIRS)."""
    return click.option(
        "--repair", type=click.Choice(REPAIRS), default=default, show_default=_shown(default), help=help
    )


def device_option(help: str, default: str | None = None) -> Decorator:
    """--device, a torch device checked before any work (device_name)."""
    return click.option("--device", default=default, show_default=_shown(default), callback=device_name, help=help)


seed_option: Decorator = click.option("--seed", type=SEED, default=0, show_default=True)
sim_workers_option: Decorator = click.option(
    "--workers", type=click.IntRange(min=1), default=1, show_default=True, help="Simulation processes."
)

# The model to generate with: an exported model folder or a training run (model_choice checks the pair).
model_option: Decorator = click.option(
    "--model",
    type=click.Path(exists=True, file_okay=False, path_type=Path),
    default=None,
    help="Model folder from `dexgys export` [default: the shipped model].",
)
run_option: Decorator = click.option(
    "--run",
    "run_dir",
    type=click.Path(exists=True, file_okay=False, path_type=Path),
    default=None,
    help="Use a training run folder instead of an exported model.",
)


def check_model_choice(model: Path | None, run_dir: Path | None) -> None:
    """--model and --run name the same thing: a usage error to give both."""
    if model is not None and run_dir is not None:
        raise click.UsageError("give --model or --run, not both")


def generator_from(model: Path | None, run_dir: Path | None, device: str = "cpu") -> Generator:
    """The Generator of --run when given, else of --model (None: the shipped model), on `device`."""
    if run_dir is not None:
        return Generator.from_run(run_dir, device=device)
    return Generator.from_pretrained(model, device=device)


# The samplers of the diffusion model (dexgys.inference.generator.Generator.generate's `sampler`).
SAMPLERS = ("ddim", "ddpm")


def sampler_options(f: Any) -> Any:
    """--sampler, --steps and --eta: how the diffusion model is sampled (check_sampler checks them together)."""
    # Applied last to first, so that --help lists them in this order.
    f = click.option(
        "--eta",
        type=FiniteRange(0.0, 1.0),
        default=None,
        help="DDIM's noise (0: deterministic, 1: ancestral) [default: the model's].",
    )(f)
    f = click.option(
        "--steps",
        type=click.IntRange(min=1),
        default=None,
        help="DDIM steps, 1 to the model's diffusion steps (100 for the shipped model) [default: the model's].",
    )(f)
    return click.option("--sampler", type=click.Choice(SAMPLERS), default="ddim", show_default=True)(f)


def check_sampler(sampler: str, steps: int | None, eta: float | None) -> None:
    """--steps and --eta belong to DDIM: a usage error with --sampler ddpm."""
    if sampler == "ddpm" and (steps is not None or eta is not None):
        raise click.UsageError("--steps and --eta are DDIM's; --sampler ddpm runs all the model's diffusion steps")


# Scoring a model on a dataset split (evaluate-model, report paper).
grasps_per_query_option: Decorator = click.option(
    "-n", "n", type=click.IntRange(min=2), default=8, show_default=True, help="Grasps per query."
)
max_queries_option: Decorator = click.option(
    "--max-queries", type=click.IntRange(min=1), default=None, help="Only this many queries, evenly spaced."
)
no_sim_option: Decorator = click.option("--no-sim", is_flag=True, help="Skip the simulated success test.")


def sim_config_option(help: str = "Simulation config TOML [default: the packaged one].") -> Decorator:
    """--config, a simulation config TOML (dexgys.sim.config), into `config_path`."""
    return click.option(
        "--config", "config_path", type=click.Path(exists=True, dir_okay=False, path_type=Path), default=None, help=help
    )


# The object collision shapes a simulation config names (dexgys.sim.config checks its own against them).
DECOMPOSITIONS = ("coacd", "hull")


def decomposition_option(help: str) -> Decorator:
    """--decomposition, the object collision shape, overriding the config's."""
    return click.option("--decomposition", type=click.Choice(DECOMPOSITIONS), default=None, help=help)
