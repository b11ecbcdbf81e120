"""What every Hydra entry point shares: plain values out of configs, checked options, the
run folder's policy, and clean exits on user errors and interruptions.

Every option an app reads goes through one of the readers here (:func:`integer`,
:func:`number`, :func:`flag`, ...), so a mistaken value (``budget=abc``,
``budget=150.7``, ``frames=0``) ends as one line naming the option and what was
expected, with exit status 2. Output folders follow torchhmc.atomic's policy.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager, suppress
from functools import wraps
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import MissingMandatoryValue, OmegaConfBaseException

from torchhmc import field_checks as fc
from torchhmc.atomic import StagedFolder, atomic_write
from torchhmc.errors import InputError
from torchhmc.resources import config_dir
from torchhmc.threads import THREADS, default_threads, set_threads

#: Exit status of a run stopped by Ctrl-C or SIGTERM (128 + SIGINT, the shell's convention).
INTERRUPTED_STATUS = 130
#: What a multirun's launcher raises when a job's process died (killed, its host lost):
#: submitit's, and joblib's (loky) for a worker of its pool.
LOST_JOB_ERRORS = ("UncompletedJobError", "TerminatedWorkerError")
#: Exit status of a multirun that lost a job (what the other jobs finished is kept).
LOST_JOB_STATUS = 1


def plain(node: Any, field: str = "config") -> dict[str, Any]:
    """A config node as a plain dict for the library (which never sees Hydra objects)."""
    if not isinstance(node, DictConfig):
        raise InputError("config", field, f"got {node!r}, expected a mapping")
    try:
        return OmegaConf.to_container(node, resolve=True, throw_on_missing=True)  # type: ignore[return-value]
    except MissingMandatoryValue as exc:
        raise InputError(
            "config", f"{field}.{exc.key}", "must be set on the command line"
        ) from None


def group_node(cfg: DictConfig, group: str) -> dict[str, Any]:
    """The config group ``group``'s node as a plain dict; a removed (``~group``) or empty
    (``group=[]``) group is refused, naming it."""
    node = cfg.get(group)
    if node is None or (isinstance(node, DictConfig) and len(node) == 0):
        raise InputError(
            "config", group, f"is empty or removed, expected one of conf/{group}/*.yaml"
        )
    return plain(node, group)


def group_source(group: str, choices: Mapping[str, Any]) -> str:
    """The file a config group's choice was read from, for error messages: the real path
    of ``GROUP/NAME.yaml`` on Hydra's search path when it can be found there (a user's
    ``--config-dir`` or ``hydra.searchpath`` first), else ``conf/GROUP/NAME.yaml``."""
    choice = choices.get(group)
    found = _config_file(f"{group}/{choice}.yaml")
    return f"conf/{group}/{choice}.yaml" if found is None else str(found)


def _config_file(relative: str) -> Path | None:
    """The config file ``relative`` (``GROUP/NAME.yaml``, ``track.yaml``) as Hydra's search
    path finds it (a user's ``--config-dir`` first), or None outside a Hydra run."""
    try:
        from hydra.core.hydra_config import HydraConfig

        sources = HydraConfig.get().runtime.config_sources
    except (ImportError, ValueError, OmegaConfBaseException):
        sources = []
    for source in sources:
        path = str(source.get("path", ""))
        if source.get("schema") == "file":
            folder = Path(path)
        elif source.get("schema") == "pkg" and path == "torchhmc.conf":
            folder = config_dir()
        else:
            continue
        candidate = folder / relative
        if candidate.is_file():
            return candidate
    return None


def _yaml_mapping(path: Path | None) -> dict[str, Any]:
    """The YAML mapping in ``path`` (empty when there is none or it is no mapping)."""
    import yaml

    if path is None:
        return {}
    try:
        loaded = yaml.safe_load(path.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return {}
    return loaded if isinstance(loaded, dict) else {}


def refuse_added_keys() -> None:
    """Refuse a Hydra override that adds a key the app does not know (``+filtr=apf``,
    ``+budgte=10``, ``++filter.sigmaa=1``): Hydra takes them silently, and a misspelt
    option left at its default is a silently wrong run. Known: the app's config file's
    keys, the groups of its defaults list and the keys a choice in the global package
    sets (a study preset). A key added under a known one
    (``+filter.bogus=1``, ``+auto_init.foo=1``) is checked by that block's reader."""
    import difflib

    try:
        from hydra.core.hydra_config import HydraConfig

        hydra_cfg = HydraConfig.get()
        overrides = list(hydra_cfg.overrides.task)
        app = str(hydra_cfg.job.config_name)
        choices = hydra_cfg.runtime.choices
    except (ImportError, ValueError, OmegaConfBaseException):
        return
    primary = _yaml_mapping(_config_file(f"{app}.yaml"))
    groups = {
        next(iter(entry))
        for entry in primary.get("defaults") or []
        if isinstance(entry, dict) and not str(next(iter(entry))).startswith("override")
    }
    known_keys = {str(k) for k in primary if k != "defaults"} | groups
    for group in groups:  # a choice in the global package adds its keys (conf/study/*.yaml)
        path = _config_file(f"{group}/{choices.get(group)}.yaml")
        if path is not None and "@package _global_" in path.read_text(errors="replace")[:500]:
            known_keys |= {str(k) for k in _yaml_mapping(path) if k != "defaults"}
    known = sorted(known_keys)
    for override in overrides:
        if not override.startswith("+"):
            continue
        key = override.lstrip("+").partition("=")[0].strip()
        top = key.partition(".")[0]
        if top == "hydra" or top.startswith("hydra/") or not primary:
            continue
        if top not in known:
            close = difflib.get_close_matches(top, known, n=1)
            hint = f" (did you mean {close[0]}?)" if close else ""
            raise InputError(
                app,
                key,
                f"unknown option (added by {override}){hint}, expected one of {known}",
            )


# -- options -------------------------------------------------------------------------------


def _value(cfg: DictConfig, key: str) -> Any:
    try:
        return OmegaConf.select(cfg, key, throw_on_missing=True)
    except MissingMandatoryValue:
        raise InputError("config", key, "must be set on the command line") from None


#: The largest ``seed`` an app takes (torchhmc.field_checks says why).
MAX_SEED = fc.MAX_SEED


def read(cfg: DictConfig, key: str, source: str, rule: fc.Check) -> Any:
    """Option ``key`` made its field's type (:meth:`Check.coerce`) and checked by ``rule``,
    the one way every option is read (torchhmc.field_checks)."""
    return fc.check(rule, rule.coerce(_value(cfg, key)), source, key)


def config_options(cfg: DictConfig, cls: Any, keys: tuple[str, ...]) -> dict[str, Any]:
    """The options ``keys`` that ``cfg`` sets, for the settings dataclass ``cls``: each made
    its field's type (a whole float for an integer, an int for a number); ``cls`` checks
    them when made, so a bad value reaches it as the user wrote it."""
    rules = fc.schema(cls)
    values = {}
    for key in keys:
        if key in cfg:
            value = _value(cfg, key)
            values[key] = rules[key].read(value) if key in rules else value
    return values


def integer(
    cfg: DictConfig,
    key: str,
    source: str,
    minimum: int | None = None,
    optional: bool = False,
    maximum: int | None = None,
) -> Any:
    """Option ``key`` as an int (``150.7``, ``abc`` and ``true`` are refused), at least
    ``minimum`` and at most ``maximum``; None when ``optional`` and unset."""
    value = _value(cfg, key)
    if value is None and optional:
        return None
    rule = fc.integer(minimum, maximum)
    return fc.check(rule, rule.coerce(value), source, key)


def number(
    cfg: DictConfig,
    key: str,
    source: str,
    minimum: float | None = None,
    above: float | None = None,
    maximum: float | None = None,
    optional: bool = False,
) -> Any:
    """Option ``key`` as a finite float, ``>= minimum``, ``> above`` and ``<= maximum``
    where given; None when ``optional`` and unset."""

    def shown(bound: float | None) -> float | None:  # 0.0 reads "0", as the user writes it
        return int(bound) if bound is not None and float(bound).is_integer() else bound

    value = _value(cfg, key)
    if value is None and optional:
        return None
    rule = fc.number(shown(minimum), shown(maximum), above=shown(above), interval=False)
    if fc.is_number(value) and not rule.accepts(value):  # out of range: 1e+06, as typed
        raise InputError(source, key, f"got {float(value):g}, expected {rule.expected}")
    return fc.check(rule, value, source, key)


def flag(cfg: DictConfig, key: str, source: str) -> bool:
    """Option ``key`` as true or false (``yes``, ``1`` and ``abc`` are refused)."""
    return read(cfg, key, source, fc.boolean())


def choice(cfg: DictConfig, key: str, source: str, allowed: tuple[str, ...]) -> str:
    """Option ``key``, one of ``allowed``."""
    return read(cfg, key, source, fc.one_of(allowed))


def text(cfg: DictConfig, key: str, source: str, what: str) -> str:
    """Option ``key`` as a non-empty string (``what`` says what it names)."""
    value = _value(cfg, key)
    if value is None or value is True or value is False or str(value).strip() in ("", "???"):
        raise InputError(source, key, f"must be set: {key}={what}")
    if isinstance(value, list | dict | DictConfig) or OmegaConf.is_config(value):
        raise InputError(source, key, f"got {value!r}, expected {what}")
    return str(value)


def frame_range(
    start: int, frames: int | None, num_frames: int, source: str, where: str | Path
) -> tuple[int, int]:
    """[start, stop) of a sequence of ``num_frames`` frames, from the ``start`` and ``frames``
    options (already checked as integers >= 0 and >= 1); out of range is refused."""
    if start >= num_frames:
        raise InputError(
            source,
            "start",
            f"got {start}, but {where} has {num_frames} frames (0..{num_frames - 1})",
        )
    if frames is None:
        return start, num_frames
    if start + frames > num_frames:
        raise InputError(
            source,
            "frames",
            f"got {frames} from start={start}, but {where} has {num_frames} frames "
            f"(at most frames={num_frames - start})",
        )
    return start, start + frames


# -- run folders ----------------------------------------------------------------------------


def output_option(cfg: DictConfig, source: str) -> tuple[Path, bool]:
    """The ``out`` and ``overwrite`` options, checked."""
    out = text(cfg, "out", source, "FOLDER")
    return Path(out), flag(cfg, "overwrite", source) if "overwrite" in cfg else False


def staged_output(cfg: DictConfig, source: str, kind: str) -> StagedFolder:
    """The run folder ``out`` staged by torchhmc.atomic's policy, checked before any work:
    an existing non-empty ``out`` is refused unless ``overwrite=true``, which replaces a
    torchhmc-made folder whole; a read-only place is refused."""
    out, overwrite = output_option(cfg, source)
    return StagedFolder(out, kind, overwrite)


def save_config(cfg: DictConfig, folder: Path) -> None:
    """The composed config and the command-line overrides as ``.hydra/config.yaml`` and
    ``.hydra/overrides.yaml`` in ``folder`` (Hydra's own names: the run folder is written
    by torchhmc, staged, so Hydra itself writes nothing there)."""
    from hydra.core.hydra_config import HydraConfig

    record = folder / ".hydra"
    text_ = OmegaConf.to_yaml(cfg, resolve=False)
    atomic_write(record / "config.yaml", lambda tmp: tmp.write_text(text_))
    try:
        overrides = list(HydraConfig.get().overrides.task)
    except ValueError:
        overrides = []
    atomic_write(
        record / "overrides.yaml",
        lambda tmp: tmp.write_text(OmegaConf.to_yaml(OmegaConf.create(overrides))),
    )


#: What Hydra writes for a multirun launch: ``multirun.yaml`` in its sweep folder, and per
#: job ``N/.hydra/{config,hydra,overrides}.yaml``.
_LAUNCH_FILES = ("config.yaml", "hydra.yaml", "overrides.yaml")


def discard_launch_record(out: Path) -> None:
    """Remove what Hydra wrote for this launch inside ``out`` (``out/hydra/DATE/``: its
    multirun.yaml, the jobs' ``.hydra/`` records) when ``out`` is refused: a user's folder
    gets nothing new. Only those files by name and folders left empty are removed."""
    try:
        from hydra.core.hydra_config import HydraConfig

        sweep = Path(str(HydraConfig.get().sweep.dir))
    except (ImportError, ValueError, OmegaConfBaseException):
        return
    if (
        not sweep.is_dir()
        or sweep.parent.name != "hydra"
        or sweep.parent.parent.resolve() != out.resolve()
    ):
        return
    jobs = [p for p in sweep.iterdir() if p.is_dir() and p.name.isdigit()]
    for job in jobs:
        for name in _LAUNCH_FILES:
            (job / ".hydra" / name).unlink(missing_ok=True)
    (sweep / "multirun.yaml").unlink(missing_ok=True)
    for folder in [*(j / ".hydra" for j in jobs), *jobs, sweep, sweep.parent]:
        with suppress(OSError):
            folder.rmdir()  # only when empty


# -- exits ----------------------------------------------------------------------------------


class StopRequest:
    """Set by the first Ctrl-C or SIGTERM while :func:`stop_requests` is active: the work
    finishes its current step and stops cleanly. A second signal stops at once."""

    def __init__(self) -> None:
        self.signal: int | None = None

    def __bool__(self) -> bool:
        return self.signal is not None

    @property
    def name(self) -> str:
        return "" if self.signal is None else signal.Signals(self.signal).name


@contextmanager
def stop_requests() -> Iterator[StopRequest]:
    """Turn SIGINT and SIGTERM into a :class:`StopRequest` for the body of the ``with``."""
    request = StopRequest()

    def handle(signum: int, _frame: Any) -> None:
        if request:
            raise KeyboardInterrupt(signal.Signals(signum).name)  # asked twice: now
        request.signal = signum

    previous = {s: signal.signal(s, handle) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield request
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def _config_dirs() -> list[Path]:
    """Where this command line's config files come from: ``--config-dir``/``-cd``, then ours."""
    dirs, argv = [], sys.argv[1:]
    for i, arg in enumerate(argv):
        if arg in ("--config-dir", "-cd") and i + 1 < len(argv):
            dirs.append(Path(argv[i + 1]))
        elif arg.startswith("--config-dir="):
            dirs.append(Path(arg.partition("=")[2]))
    return [*dirs, config_dir()]


def _undecodable_config() -> str:
    """The config file that is not UTF-8 text (Python's error does not say which)."""
    for folder in _config_dirs():
        for path in sorted(folder.rglob("*.yaml")):
            try:
                path.read_text(encoding="utf-8")
            except (OSError, UnicodeDecodeError):
                return str(path)
    return "a config file"


class _TaskState:
    """Whether the app's task has started in this console-script call (an OSError before
    it is Hydra's set-up failing on out=, one after it is the app's own)."""

    started = False


_TASK = _TaskState()


def hydra_entry(hydra_main: Callable[..., Any]) -> Callable[..., Any]:
    """The console script around a ``@hydra.main`` function: what goes wrong while Hydra
    reads the configs (a YAML syntax error or a binary file in a body or rig file, an
    unknown group choice, a malformed override) ends as one line naming the real file,
    and exit status 2, instead of Hydra's traceback."""
    import yaml
    from hydra.errors import HydraException

    @wraps(hydra_main)
    def entry(*args: Any, **kwargs: Any) -> Any:
        previous = os.environ.get("HYDRA_FULL_ERROR")
        os.environ["HYDRA_FULL_ERROR"] = "1"  # Hydra re-raises instead of printing
        _TASK.started = False
        try:
            return hydra_main(*args, **kwargs)
        except yaml.YAMLError as exc:
            mark_ = getattr(exc, "problem_mark", None)
            where = f"{mark_.name}: line {mark_.line + 1}" if mark_ is not None else "config"
            problem = getattr(exc, "problem", None) or "syntax error"
            print(f"error: {where}: not valid YAML ({problem})", file=sys.stderr)
        except UnicodeDecodeError:
            print(
                f"error: {_undecodable_config()}: not a text file, expected YAML", file=sys.stderr
            )
        except (HydraException, OmegaConfBaseException) as exc:
            message = " ".join(str(exc).split())
            print(f"error: config: {message}", file=sys.stderr)
        except OSError as exc:  # after HydraException: a missing config is an IOError too
            if _TASK.started or exc.filename is None:
                raise  # the app's own failure, not Hydra's set-up
            # Hydra makes a multirun's sweep folder (under out=) before any job starts
            print(
                f"error: {exc.filename}: out: cannot be made ({exc.strerror}), expected out= "
                "a folder that can be made and written",
                file=sys.stderr,
            )
        except Exception as exc:
            if type(exc).__name__ not in LOST_JOB_ERRORS:
                raise
            first = (str(exc).strip().splitlines() or [""])[0]
            print(
                f"error: a job's process was lost ({type(exc).__name__}: {first}); the jobs "
                "that finished are kept: run the same command again to resume",
                file=sys.stderr,
            )
            sys.exit(LOST_JOB_STATUS)
        except KeyboardInterrupt:  # while Hydra reads the configs: nothing started yet
            print("interrupted: nothing was started", file=sys.stderr)
            sys.exit(INTERRUPTED_STATUS)
        finally:
            if previous is None:
                os.environ.pop("HYDRA_FULL_ERROR", None)
            else:
                os.environ["HYDRA_FULL_ERROR"] = previous
        sys.exit(2)

    return entry


@contextmanager
def terminate_as_interrupt() -> Iterator[None]:
    """SIGTERM raises KeyboardInterrupt (as Ctrl-C does) in the body of the ``with``, so
    that every app stops the one way: its staged output given up, one line, status 130.
    (:func:`stop_requests` inside it takes both signals over for a graceful stop.)"""
    if threading.current_thread() is not threading.main_thread():
        yield  # signals reach the main thread only (a launcher's worker thread)
        return

    def handle(signum: int, _frame: Any) -> None:
        raise KeyboardInterrupt(signal.Signals(signum).name)

    previous = signal.signal(signal.SIGTERM, handle)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def user_errors_exit(task: Callable[..., Any]) -> Callable[..., Any]:
    """Turn an :class:`InputError` (or a config the user broke, e.g. ``~cues``) raised by
    ``task`` into one clear line and exit status 2; Ctrl-C or SIGTERM into one line
    and 130."""

    @wraps(task)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        _TASK.started = True
        try:
            with terminate_as_interrupt():
                refuse_added_keys()
                return task(*args, **kwargs)
        except InputError as exc:
            print(f"error: {exc}", file=sys.stderr)
            sys.exit(2)
        except OmegaConfBaseException as exc:
            key = getattr(exc, "full_key", None) or getattr(exc, "key", None)
            message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            print(f"error: config: {key}: {message}", file=sys.stderr)
            sys.exit(2)
        except KeyboardInterrupt as exc:
            name = exc.args[0] if exc.args else "SIGINT"
            print(f"interrupted ({name}): nothing was completed or replaced", file=sys.stderr)
            sys.exit(INTERRUPTED_STATUS)

    return wrapper


def apply_threads(cfg: DictConfig, app: str) -> int:
    """Size the process's thread pools from the ``threads`` option (null: the cores
    this process may use, or ``OMP_NUM_THREADS`` where set) and return the count;
    see :mod:`torchhmc.threads`."""
    asked = read(cfg, "threads", app, THREADS)
    count = default_threads() if asked is None else asked
    set_threads(count, torch_threads(cfg, count))
    return count


def torch_threads(cfg: DictConfig, count: int) -> int:
    """torch's share of ``count``: 1 where the likelihood's kernel runs in numba on the
    CPU (a track or a study with ``cues.backend`` auto or numba, no ``compile``: torch
    then computes only small tensors, for which a woken pool costs more than it
    gives), else ``count`` (the torch backends, a GPU run's CPU side, the other apps)."""
    cues = cfg.get("cues")
    backend = cues.get("backend", "auto") if isinstance(cues, DictConfig) else None
    on_cpu = str(cfg.get("device", "cpu")) == "cpu"
    numba_kernel = backend in ("auto", "numba") and not cfg.get("compile", False)
    return 1 if on_cpu and numba_kernel else count
