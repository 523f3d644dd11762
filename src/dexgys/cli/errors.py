"""Turn the library's own errors into one clear message instead of a traceback."""

from __future__ import annotations

import click


def _known_errors() -> tuple[type[BaseException], ...]:
    from dexgys.assets import AssetError
    from dexgys.data.builder import BuildError
    from dexgys.data.guidance import GuidanceError
    from dexgys.data.records import RecordError
    from dexgys.hands.builders.common import HandBuildError
    from dexgys.hands.config import HandConfigError
    from dexgys.inference.generator import InferenceError
    from dexgys.models.text import TextEncoderError
    from dexgys.objects import ObjectError
    from dexgys.sim.config import SimConfigError
    from dexgys.sim.scene import SceneError
    from dexgys.synthesis.hoir import MappingError
    from dexgys.synthesis.intents import IntentError
    from dexgys.synthesis.records import RecordError as HumanRecordError
    from dexgys.training.errors import TrainConfigError, TrainError
    from dexgys.viz.render import RenderError

    return (AssetError, BuildError, GuidanceError, HandBuildError, HandConfigError, HumanRecordError, IntentError,
            InferenceError, TextEncoderError, TrainConfigError, TrainError,
            MappingError, ObjectError, RecordError, RenderError, SceneError, SimConfigError)


def run_guarded(group: click.Group, argv: list[str]) -> int:
    """Run a click group; library errors print as `error: ...` and exit with status 2."""
    try:
        group.main(args=argv, standalone_mode=False)
    except click.exceptions.Abort:
        click.echo("aborted", err=True)
        return 130
    except click.ClickException as exc:
        exc.show()
        return exc.exit_code
    except _known_errors() as exc:
        click.echo(f"error: {exc}", err=True)
        return 2
    return 0
