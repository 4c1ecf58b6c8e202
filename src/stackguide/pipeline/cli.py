"""Running a stage as a Hydra app, with bad input reported as one clear line.

``stage_main(name, schema, task)`` returns the entry point of ``stages/<name>.py``. Before Hydra
runs (single run or ``-m`` multirun, any launcher), the command-line overrides are composed once
per swept value against the typed schema and validated, so a wrong key, type or range stops the
command with ``error: ...`` on one line, exit status 2, before any output is touched.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import logging
import os
import sys
import typing
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, Protocol, TypeVar

import hydra
import yaml
from hydra.core.config_store import ConfigStore
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, ListConfig, OmegaConf, open_dict

from stackguide.base import frozen
from stackguide.base.errors import (
    ConfigError,
    DataFileError,
    ModelFileError,
    SplitError,
    StageError,
    causes,
    first_line,
    require_finite,
)
from stackguide.base.interrupts import Terminated, install_signal_handlers
from stackguide.base.io import OutputError
from stackguide.base.paths import CONF_DIR
from stackguide.pipeline import sweeps
from stackguide.pipeline.tracking import check_tracking, ensure_store

log = logging.getLogger("stackguide")

# conf/hydra/launcher/joblib.yaml shadows the joblib plugin's config of the same name on
# purpose (dvc.yaml asks for hydra/launcher=joblib); Hydra validates it against the plugin's
# schema and says so on every multirun. The file is complete without that schema.
warnings.filterwarnings("ignore", category=UserWarning,
                        message=r"\s*'hydra/launcher/joblib' is validated against ConfigStore")


class _Validates(Protocol):
    def validate(self) -> None: ...


# a stage's config schema (a dataclass with ``validate()``); ``to_validated`` returns one
_Schema = TypeVar("_Schema", bound=_Validates)

EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130  # as a shell reports SIGINT; SIGTERM gives 143
EXIT_TERMINATED = 143


# what a user can cause: each ends the stage with one line and exit 2
USER_ERRORS = (ConfigError, StageError, OutputError, DataFileError, SplitError, ModelFileError)


def stage_main(name: str, schema: type[_Schema], task: Callable[[_Schema], Any],
               config: str | None = None) -> Callable[[], Any]:
    """Entry point running ``task(validated_config)`` for the primary config ``conf/<config>.yaml``
    (``config`` defaults to ``name``; Hydra's ``--config-name`` chooses another).

    ``schema`` is the dataclass of the whole config, stored as ``<name>_schema`` for the YAML
    defaults lists; ``task`` receives an instance of it.
    """
    default = config or name
    register_schema(name, schema)

    @hydra.main(config_path=str(CONF_DIR), config_name=default, version_base="1.3")
    def _hydra_entry(cfg: DictConfig) -> Any:
        install_signal_handlers()  # again: a launcher's worker process runs only this
        try:
            result = task(to_validated(cfg, schema))
        except Exception as err:
            if isinstance(err, USER_ERRORS):  # e.g. a damaged model file, in any stage
                stage, job = HydraConfig.get().job.config_name, sweeps.current_job()
                if job is None or not sweeps.collecting():
                    fail(stage, err)
                # one job of a sweep: said and recorded; the sweep's other jobs still run
                print(f"error: {stage}: job {sweeps.label(*job)}: {err}", file=sys.stderr)
                sweeps.record(str(err))
                return None
            raise
        sweeps.record(None)
        return result

    def entry() -> Any:
        args = sys.argv[1:]
        config = default
        install_signal_handlers()
        try:
            try:
                line = command_line(args)
                if line is not None:
                    config = line.config_name or default
                    preflight(config, schema, line.overrides, multirun=line.multirun,
                              search=line.search)
            except USER_ERRORS as err:
                fail(config, err)
            try:
                check_tracking()  # before any work: a bad URI or a silent server
                if "-m" in args or "--multirun" in args:
                    ensure_store()  # before parallel jobs (joblib, submitit) race to create it
            except ConfigError as err:
                fail(config, err)
            if line is None or not line.multirun:
                return _hydra_entry()
            jobs = sweep_job_overrides(line.overrides, line.search)
            with sweeps.outcome_folder() as folder:
                _hydra_entry()
                unfinished = sweeps.summary(folder, jobs)
            if unfinished:
                fail(config, unfinished)
            return None
        except KeyboardInterrupt:
            print(f"error: {config}: interrupted; outputs not written", file=sys.stderr)
            sys.exit(EXIT_INTERRUPTED)
        except Terminated:
            print(f"error: {config}: terminated; outputs not written", file=sys.stderr)
            sys.exit(EXIT_TERMINATED)

    return entry


def register_schema(name: str, schema: type) -> None:
    """Store the stage's schema as ``<name>_schema`` (the name its YAML defaults list uses): its
    Hydra view (``base.frozen``), in which the frozen specs inside it can be composed."""
    ConfigStore.instance().store(name=f"{name}_schema", node=frozen.hydra_view(schema))


def fail(stage: str, err: BaseException) -> None:
    """Report a user error on one line and exit with status 2."""
    print(f"error: {stage}: {err}", file=sys.stderr)
    sys.exit(EXIT_BAD_INPUT)


def to_validated(cfg: DictConfig, schema: type[_Schema]) -> _Schema:
    """DictConfig -> validated schema instance (raises ConfigError).

    Interpolations are resolved here, on a copy, and each value is checked against its field's
    type (:func:`resolve_checked`; ``${oc.env:UNSET}`` or ``out=${out}`` fail with the key).
    A non-finite number in any field is refused before the schema's own checks run.
    """
    from omegaconf.errors import OmegaConfBaseException

    extra = next(unknown_keys(cfg), None)
    if extra is not None:
        raise ConfigError(f"unknown config key '{extra}'")
    try:
        resolved = copy.deepcopy(cfg)
        resolve_checked(resolved)
        obj = frozen.from_view(OmegaConf.to_object(resolved))
    except OmegaConfBaseException as err:
        raise ConfigError(describe_composition_error(err)) from None
    if not isinstance(obj, schema):
        raise ConfigError(f"config is not a {schema.__name__}")
    require_finite(obj)
    obj.validate()
    return obj


def resolve_checked(node: DictConfig | ListConfig) -> None:
    """Resolve every interpolation under ``node`` in place, putting each value back through
    OmegaConf's assignment, which checks it against the field's type and names the key.
    ``OmegaConf.to_object`` alone lets an interpolated value stand in for a list or a mapping
    unchecked (``conditions=${oc.env:HOME}`` gave the study a string for its conditions), and
    ``OmegaConf.resolve``'s own error names no key."""
    keys = list(node.keys()) if isinstance(node, DictConfig) else range(len(node))
    for key in keys:
        child = node._get_node(key)
        if child._is_interpolation():
            node[key] = node[key]
            child = node._get_node(key)
        if isinstance(child, DictConfig | ListConfig) and not (child._is_none()
                                                                or child._is_missing()):
            resolve_checked(child)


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


# flags after which Hydra runs no task (help, printing the config, shell completion)
_NO_TASK = ("help", "hydra_help", "cfg", "info", "shell_completion", "experimental_rerun")


@dataclasses.dataclass(frozen=True)
class ConfigSearch:
    """Where Hydra looks for configs: ``--config-path`` (the primary folder, absolute or, as
    Hydra reads it, relative to this file's folder; default conf/) and ``--config-dir`` (a
    folder searched before it)."""

    config_path: str | None = None
    config_dir: str | None = None

    def primary(self) -> Path:
        if self.config_path is None:
            return CONF_DIR
        return Path(os.path.normpath(Path(__file__).resolve().parent / self.config_path))

    def extra(self) -> Path | None:
        """The ``--config-dir`` folder, absolute (as Hydra makes it), or None."""
        return Path(os.path.abspath(self.config_dir)) if self.config_dir else None

    def folders(self) -> list[Path]:
        """The folders searched, first first (Hydra's own configs aside)."""
        extra = self.extra()
        return [self.primary()] if extra is None else [extra, self.primary()]


class CommandLine(typing.NamedTuple):
    config_name: str | None
    overrides: list[str]
    multirun: bool
    search: ConfigSearch = ConfigSearch()


def command_line(args: list[str]) -> CommandLine | None:
    """The --config-name, overrides, multirun flag and config folders of a stage's command
    line, parsed as Hydra parses it.

    None when Hydra would run no task (``--help``, ``--cfg job``, ...). A malformed command
    line raises ConfigError instead of argparse's usage text.
    """
    from hydra._internal.utils import get_args_parser

    parser = get_args_parser()

    def error(message: str) -> None:
        raise ConfigError(f"bad command line {args}: {message}")

    parser.error = error  # type: ignore[method-assign]
    ns = parser.parse_args(args)
    if any(getattr(ns, flag) for flag in _NO_TASK):
        return None
    return CommandLine(ns.config_name, list(ns.overrides), bool(ns.multirun),
                       ConfigSearch(ns.config_path, ns.config_dir))


@contextlib.contextmanager
def _hydra_context(search: ConfigSearch = ConfigSearch()) -> Iterator[Any]:
    """Hydra initialised on the folders of ``search`` as a stage's Hydra app would be (yields
    its config loader), cleared afterwards. A folder that does not exist is a ConfigError."""
    from hydra._internal.hydra import Hydra
    from hydra._internal.utils import create_config_search_path
    from hydra.core.config_search_path import SearchPathQuery
    from hydra.core.global_hydra import GlobalHydra

    extra, primary = search.extra(), search.primary()
    if extra is not None and not extra.is_dir():
        raise ConfigError(f"--config-dir={search.config_dir}: no such folder {extra}")
    if not primary.is_dir():
        raise ConfigError(f"--config-path={search.config_path}: no such folder {primary}")
    path = create_config_search_path(str(primary))
    if extra is not None:
        path.prepend(provider="command-line", path=f"file://{extra}",
                     anchor=SearchPathQuery(provider="schema"))
    GlobalHydra.instance().clear()
    try:
        Hydra.create_main_hydra2(task_name="preflight", config_search_path=path)
        yield GlobalHydra.instance().config_loader()
    finally:
        GlobalHydra.instance().clear()


def compose(name: str, overrides: list[str]) -> DictConfig:
    """Compose ``conf/<name>.yaml`` with overrides, errors turned into one-line ConfigErrors."""
    with _hydra_context():
        return _compose(name, overrides)


def _compose(name: str, overrides: list[str],
             search: ConfigSearch = ConfigSearch()) -> DictConfig:
    """Compose inside ``_hydra_context``; ``hydra.*`` overrides are checked, then dropped."""
    from hydra import compose as hydra_compose
    from omegaconf.errors import InterpolationToMissingValueError

    try:
        cfg = hydra_compose(name, overrides=overrides, return_hydra_config=True)
        for o in overrides:  # the overridden hydra values must resolve (others are Hydra's)
            key = o.split("=", 1)[0].lstrip("+~")
            if key.startswith("hydra.") and "=" in o:
                try:
                    OmegaConf.select(cfg, key, throw_on_resolution_failure=True)
                except InterpolationToMissingValueError:  # set by Hydra when the job runs
                    pass
    except Exception as err:  # hydra/omegaconf composition errors
        raise ConfigError(describe_composition_error(err, search)) from None
    with open_dict(cfg):
        del cfg["hydra"]
    return cfg


def preflight(name: str, schema: type, args: list[str], multirun: bool = True,
              search: ConfigSearch = ConfigSearch()) -> list[Any]:
    """Compose and validate the config for every value of every swept override; returns the
    validated configs (one per variant).

    ``args`` are Hydra overrides (``hydra.*`` and config groups included); a sweep (``a=1,2``,
    ``glob(...)``, ``range(...)``) needs ``multirun`` and must give at least one value.
    ``search`` holds the config folders of ``--config-path`` / ``--config-dir``, if given.
    """
    from hydra.core.override_parser.overrides_parser import OverridesParser

    with _hydra_context(search) as loader:
        try:
            parsed = OverridesParser.create(config_loader=loader).parse_overrides(args)
        except Exception as err:
            raise ConfigError(f"cannot parse overrides {args}: {first_line(err)}") from None
        sweeps = {}
        for i, o in enumerate(parsed):
            if o.is_sweep_override():
                if not multirun:
                    raise ConfigError(f"{o.input_line}: a sweep needs -m (for a list write "
                                      "key=[a,b]; for a string with a comma, quote it)")
                try:
                    values = list(o.sweep_string_iterator())
                except Exception as err:
                    raise ConfigError(f"{o.input_line}: {first_line(err)}") from None
                if not values:
                    raise ConfigError(f"{o.input_line}: the sweep gives no value (glob() "
                                      "matches the options of a config group only)")
                sweeps[i] = values
        base = [f"{o.get_key_element()}={sweeps[i][0]}" if i in sweeps else o.input_line
                for i, o in enumerate(parsed)]
        variants = [base]
        for i, values in sweeps.items():
            for value in values[1:]:
                variants.append([*base[:i], f"{parsed[i].get_key_element()}={value}",
                                 *base[i + 1:]])
        return [to_validated(_compose(name, overrides, search), schema)
                for overrides in variants]


def sweep_job_overrides(args: list[str],
                        search: ConfigSearch = ConfigSearch()) -> list[list[str]]:
    """The task overrides of each job Hydra's basic sweeper makes of this command line, by job
    number (``hydra.*`` and ``hydra/...`` overrides are the sweep's, not a job's)."""
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra.core.override_parser.overrides_parser import OverridesParser

    with _hydra_context(search) as loader:
        parsed = OverridesParser.create(config_loader=loader).parse_overrides(args)
        task = [o for o in parsed if not o.is_hydra_override()]
        return [job for batch in BasicSweeper.split_arguments(task, None) for job in batch]


def describe_composition_error(err: BaseException,
                               search: ConfigSearch = ConfigSearch()) -> str:
    """One line naming the key and value from Hydra's and OmegaConf's chained errors (the
    YAML file that does not parse, among the folders of ``search``)."""
    from omegaconf.errors import (
        ConfigAttributeError,
        ConfigKeyError,
        OmegaConfBaseException,
        )

    chain = causes(err)
    if any(isinstance(e, yaml.YAMLError) for e in chain):
        return broken_conf_file(search.folders()) or first_line(err)
    for e in chain:
        if isinstance(e, OmegaConfBaseException):
            key = getattr(e, "full_key", None) or getattr(e, "key", None)
            if isinstance(e, ConfigKeyError | ConfigAttributeError):
                return f"unknown config key '{key}'" if key else first_line(e)
            return f"{key}: {first_line(e)}" if key else first_line(e)
    return first_line(err)


def broken_conf_file(folders: list[Path]) -> str | None:
    """'<file>: line L, column C: <problem>' for the first YAML file under ``folders`` that
    does not parse (Hydra's own message names no file), or None if all parse."""
    for path in (p for folder in folders for p in sorted(folder.rglob("*.yaml"))):
        try:
            yaml.safe_load(path.read_text())
        except yaml.MarkedYAMLError as err:
            mark = err.problem_mark
            where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
            return f"{path}: {where}" + " ".join(t for t in (err.context, err.problem) if t)
        except (yaml.YAMLError, OSError, UnicodeDecodeError) as err:
            return f"{path}: {first_line(err)}"
    return None
