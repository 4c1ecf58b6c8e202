"""Running a stage as a Hydra app, with bad input reported as one clear line.

``stage_main(name, schema, task)`` returns the entry point of ``stages/<name>.py``. Before Hydra
runs (single run or ``-m`` multirun, any launcher), the command-line overrides are composed once
per swept value against the typed schema and validated, so a wrong key, type or range stops the
command with ``error: ...`` on one line, exit status 2, before any output is touched.
"""

from __future__ import annotations

import dataclasses
import logging
import sys
import warnings
from collections.abc import Callable, Iterator
from typing import Any

import hydra
from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, ListConfig, OmegaConf

from stackguide.base.errors import (
    ConfigError,
    DataFileError,
    ModelFileError,
    SplitError,
    StageError,
    first_line,
)
from stackguide.base.interrupts import Terminated, install_signal_handlers
from stackguide.base.io import OutputError
from stackguide.base.paths import CONF_DIR
from stackguide.pipeline.tracking import check_tracking, ensure_store

log = logging.getLogger("stackguide")

# conf/hydra/launcher/joblib.yaml shadows the joblib plugin's config of the same name on
# purpose (dvc.yaml asks for hydra/launcher=joblib); Hydra validates it against the plugin's
# schema and says so on every multirun. The file is complete without that schema.
warnings.filterwarnings("ignore", category=UserWarning,
                        message=r"\s*'hydra/launcher/joblib' is validated against ConfigStore")

EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130  # as a shell reports SIGINT; SIGTERM gives 143
EXIT_TERMINATED = 143


# what a user can cause: each ends the stage with one line and exit 2
USER_ERRORS = (ConfigError, StageError, OutputError, DataFileError, SplitError, ModelFileError)


def stage_main(name: str, schema: type, task: Callable[[Any], Any],
               config: str | None = None) -> Callable[[], Any]:
    """Entry point running ``task(validated_config)`` for the primary config ``conf/<config>.yaml``
    (``config`` defaults to ``name``; Hydra's ``--config-name`` chooses another).

    ``schema`` is the dataclass of the whole config, stored as ``<name>_schema`` for the YAML
    defaults lists; ``task`` receives an instance of it.
    """
    default = config or name
    ConfigStore.instance().store(name=f"{name}_schema", node=schema)

    @hydra.main(config_path=str(CONF_DIR), config_name=default, version_base="1.3")
    def _hydra_entry(cfg: DictConfig) -> Any:
        install_signal_handlers()  # again: a launcher's worker process runs only this
        try:
            return task(to_validated(cfg, schema))
        except Exception as err:
            if isinstance(err, USER_ERRORS):  # e.g. a damaged model file, in any stage
                fail(config_name(sys.argv[1:], default)[0], err)
            raise

    def entry() -> Any:
        args = sys.argv[1:]
        config, rest = config_name(args, default)
        install_signal_handlers()
        try:
            if not any(a.startswith("-") and a not in ("-m", "--multirun") for a in rest):
                try:
                    preflight(config, schema, [a for a in rest if a not in ("-m", "--multirun")])
                except USER_ERRORS as err:
                    fail(config, err)
            try:
                check_tracking()  # before any work: a bad URI or a silent server
                if "-m" in args or "--multirun" in args:
                    ensure_store()
            except ConfigError as err:
                fail(config, err)
            return _hydra_entry()
        except KeyboardInterrupt:
            print(f"error: {config}: interrupted; outputs not written", file=sys.stderr)
            sys.exit(EXIT_INTERRUPTED)
        except Terminated:
            print(f"error: {config}: terminated; outputs not written", file=sys.stderr)
            sys.exit(EXIT_TERMINATED)

    return entry


def config_name(args: list[str], default: str) -> tuple[str, list[str]]:
    """The primary config that Hydra's ``--config-name X`` (``-cn X``, ``--config-name=X``)
    selects, else ``default``, and the other arguments. Stages report errors under it."""
    rest, name, i = [], default, 0
    while i < len(args):
        a = args[i]
        if a in ("--config-name", "-cn") and i + 1 < len(args):
            name, i = args[i + 1], i + 2
            continue
        if a.startswith("--config-name="):
            name = a.split("=", 1)[1]
        else:
            rest.append(a)
        i += 1
    return name, rest


def fail(stage: str, err: BaseException) -> None:
    """Report a user error on one line and exit with status 2."""
    print(f"error: {stage}: {err}", file=sys.stderr)
    sys.exit(EXIT_BAD_INPUT)


def to_validated(cfg: DictConfig, schema: type) -> Any:
    """DictConfig -> validated schema instance (raises ConfigError)."""
    extra = next(unknown_keys(cfg), None)
    if extra is not None:
        raise ConfigError(f"unknown config key '{extra}'")
    obj = OmegaConf.to_object(cfg)
    if not isinstance(obj, schema):
        raise ConfigError(f"config is not a {schema.__name__}")
    obj.validate()
    return obj


def unknown_keys(node: Any, prefix: str = "") -> Iterator[str]:
    """Full keys in ``node`` that its dataclass schema does not declare.

    A plain ``key=value`` override of an undeclared key fails at composition, but Hydra's
    append syntax (``+data.nn=5``) opens the struct flag, and OmegaConf.to_object then sets the
    stray key as an attribute of the dataclass, where nothing reads it: a typo ignored.
    """
    if isinstance(node, DictConfig):
        schema = OmegaConf.get_type(node)
        declared = ({f.name for f in dataclasses.fields(schema)}
                    if dataclasses.is_dataclass(schema) else None)
        for key in node.keys():
            full = f"{prefix}{key}"
            if declared is not None and key not in declared and full != "hydra":
                yield full
            yield from unknown_keys(node._get_node(key), f"{full}.")
    elif isinstance(node, ListConfig):
        for i in range(len(node)):
            yield from unknown_keys(node._get_node(i), f"{prefix.rstrip('.')}[{i}].")


def compose(name: str, overrides: list[str]) -> DictConfig:
    """Compose ``conf/<name>.yaml`` with overrides, errors turned into one-line ConfigErrors."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
            return hydra_compose(name, overrides=overrides)
    except Exception as err:  # hydra/omegaconf composition errors
        raise ConfigError(describe_composition_error(err)) from None
    finally:
        GlobalHydra.instance().clear()


def preflight(name: str, schema: type, args: list[str]) -> None:
    """Compose and validate the config for every value of every swept override."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    try:
        parsed = OverridesParser.create().parse_overrides(args)
    except Exception as err:
        raise ConfigError(f"cannot parse overrides {args}: {first_line(err)}") from None
    plain = [o for o in parsed if not o.get_key_element().startswith("hydra")]
    base = [_first_value(o) for o in plain]
    variants = [base]
    for i, o in enumerate(plain):
        if o.is_sweep_override():
            for value in list(o.sweep_string_iterator())[1:]:
                variants.append([*base[:i], f"{o.get_key_element()}={value}", *base[i + 1:]])
    for overrides in variants:
        to_validated(compose(name, overrides), schema)


def _first_value(o) -> str:
    if o.is_sweep_override():
        return f"{o.get_key_element()}={next(iter(o.sweep_string_iterator()))}"
    return o.input_line


def describe_composition_error(err: BaseException) -> str:
    """One line naming the key and value from Hydra's and OmegaConf's chained errors."""
    from omegaconf.errors import (
        ConfigAttributeError,
        ConfigKeyError,
        OmegaConfBaseException,
        )

    chain = []
    e: BaseException | None = err
    while e is not None:
        chain.append(e)
        e = e.__cause__ or e.__context__
    for e in chain:
        if isinstance(e, OmegaConfBaseException):
            key = getattr(e, "full_key", None) or getattr(e, "key", None)
            if isinstance(e, ConfigKeyError | ConfigAttributeError):
                return f"unknown config key '{key}'" if key else first_line(e)
            return f"{key}: {first_line(e)}" if key else first_line(e)
    return first_line(err)
