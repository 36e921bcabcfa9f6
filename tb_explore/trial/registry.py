"""Finding a strategy class from what the user wrote, and building it for a run.

A strategy is named in one of three ways, all resolved to a class the same way:

- ``NAME``: a built-in (``frontier``, ``random-walk``) or a strategy another installed
  package registers under the entry-point group ``tb_explore.strategies``;
- ``path/to/file.py:ClassName``: a class in a Python file (relative paths from ``base_dir``,
  by default the working directory);
- ``package.module:ClassName``: a class in an importable module.

Every problem with the name itself (no such file, module or class, a file that does not
compile, a class that cannot be built with a context) is a :class:`StrategyError`: one line
and exit code 2 in the CLI.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib
import importlib.metadata
import importlib.util
import inspect
import logging
import sys
import traceback
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from tb_explore.errors import StrategyError
from tb_explore.strategy import StrategyContext

log = logging.getLogger(__name__)

ENTRY_POINT_GROUP = "tb_explore.strategies"
USER_MODULE_PREFIX = "tb_explore_user_"  # sys.modules names of strategy files' modules
# The built-in strategies, as ``module:Class`` like any other.
BUILTIN = {
    "frontier": "tb_explore.control.strategies.frontier:FrontierExplorer",
    "random-walk": "tb_explore.control.strategies.random_walk:RandomWalk",
}


def registered_strategies() -> dict[str, str]:
    """Every strategy reachable by name: built-ins, then installed plug-ins (``module:attr``)."""
    names = dict(BUILTIN)
    for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        if ep.name in BUILTIN:
            log.warning("plug-in strategy '%s' (%s) hides a built-in: ignored", ep.name, ep.value)
            continue
        names.setdefault(ep.name, ep.value)
    return names


def is_file_spec(text: str) -> bool:
    """True when ``text`` names a class in a file (``path/file.py:Class``)."""
    path, sep, _ = text.rpartition(":")
    return bool(sep) and (path.endswith(".py") or "/" in path or "\\" in path)


def _name_key(name: str) -> str:
    """A name as compared with the registered ones (``Random_Walk`` is ``random-walk``)."""
    return name.strip().casefold().replace("_", "-")


def is_registered_name(name: str) -> bool:
    """True when ``name`` is (or reads as) a built-in's or an installed plug-in's name."""
    key = _name_key(name)
    plugins = {ep.name for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)}
    return any(_name_key(n) == key for n in (*BUILTIN, *plugins))


def strategy_label(spec: str | type) -> str:
    """A short name for a strategy spec: the built-in or plug-in name, else the class name.

    User code never gets a registered name: a class whose name is one (``my.py:frontier``,
    or a class ``frontier`` passed as an object) is labelled with its file or module
    (``my.py:frontier``, ``my_pkg.mod:frontier``). A built-in named by its module path
    (``tb_explore.control.strategies.frontier:FrontierExplorer``) is labelled by its name.
    """
    if isinstance(spec, type):
        where = f"{spec.__module__}:{spec.__qualname__}"
        builtin = next((n for n, v in BUILTIN.items() if v == where), None)
        if builtin is not None:
            return builtin
        if not is_registered_name(spec.__name__):
            return spec.__name__
        file = getattr(sys.modules.get(spec.__module__), "__file__", None)
        if spec.__module__.startswith(USER_MODULE_PREFIX) and file:
            return f"{Path(file).name}:{spec.__qualname__}"
        return where
    text = spec.strip()
    if ":" not in text:
        return text
    builtin = next((n for n, v in BUILTIN.items() if v == text), None)
    if builtin is not None:
        return builtin
    where, _, class_name = text.rpartition(":")
    if not class_name:
        return text
    if not is_registered_name(class_name):
        return class_name
    if is_file_spec(text):
        where = Path(where).name
    return f"{where}:{class_name}"


def _user_location(exc: BaseException) -> str:
    """``file:line`` of the innermost frame of a traceback (where user code raised)."""
    frames = traceback.extract_tb(exc.__traceback__)
    if not frames:
        return ""
    last = frames[-1]
    return f" ({last.filename}:{last.lineno})"


def _module_name_for(path: Path, source: str) -> str:
    digest = hashlib.sha1(f"{path}\0{source}".encode()).hexdigest()[:10]
    stem = "".join(ch if ch.isalnum() else "_" for ch in path.stem)
    return f"{USER_MODULE_PREFIX}{stem}_{digest}"


def _is_under(file: str | None, folder: Path) -> bool:
    """True when ``file`` lies in ``folder`` or below it."""
    if not file:
        return False
    try:
        return Path(file).resolve().is_relative_to(folder)
    except (OSError, ValueError):
        return False


@contextlib.contextmanager
def _beside(folder: Path) -> Iterator[None]:
    """Make the modules beside a strategy file importable while it loads, as if it were a
    script run from its folder (``import my_helpers``), and leave no trace for the next.

    The folder goes first on ``sys.path`` for the load only. Modules already imported under
    a name the folder provides (another strategy's ``my_helpers``) are set aside meanwhile
    and put back after; the modules the load imported from the folder are then dropped from
    ``sys.modules`` (the strategy keeps its references), so two strategies' helpers of the
    same name never meet.
    """
    own = {p.stem for p in folder.glob("*.py")} | {
        p.parent.name for p in folder.glob("*/__init__.py")
    }
    saved = {n: m for n, m in list(sys.modules.items()) if n.partition(".")[0] in own}
    for n in saved:
        del sys.modules[n]
    before = set(sys.modules)
    entry = str(folder)
    sys.path.insert(0, entry)
    importlib.invalidate_caches()
    try:
        yield
    finally:
        with contextlib.suppress(ValueError):
            sys.path.remove(entry)
        for n in set(sys.modules) - before:
            module = sys.modules.get(n)
            if not n.startswith(USER_MODULE_PREFIX) and _is_under(
                getattr(module, "__file__", None), folder
            ):
                del sys.modules[n]
        sys.modules.update(saved)


def load_class_from_source(source: str, filename: str, class_name: str) -> type:
    """The class ``class_name`` defined by Python ``source`` (as read from ``filename``).

    The module is registered in ``sys.modules`` under a name derived from the file and its
    text, so the same file loads once per process and its classes pickle within it. While
    it loads, the modules in the file's folder are importable (see ``_beside``).
    """
    path = Path(filename)
    name = _module_name_for(path, source)
    module = sys.modules.get(name)
    if module is None:
        spec = importlib.util.spec_from_loader(name, loader=None, origin=str(path))
        assert spec is not None
        module = importlib.util.module_from_spec(spec)
        module.__file__ = str(path)
        sys.modules[name] = module
        folder = path.resolve().parent
        try:
            code = compile(source, str(path), "exec")
            with _beside(folder):
                exec(code, module.__dict__)  # noqa: S102 - the user's own strategy file
        except SyntaxError as exc:
            del sys.modules[name]
            raise StrategyError(
                f"strategy file '{filename}' has a syntax error at line {exc.lineno}: {exc.msg}"
            ) from None
        except (Exception, SystemExit) as exc:  # sys.exit() at import is a failure too
            del sys.modules[name]
            raise StrategyError(
                f"strategy file '{filename}' failed to load: {type(exc).__name__}: {exc}"
                f"{_user_location(exc)}"
            ) from None
    return _class_of(module, class_name, f"file '{filename}'")


def _class_of(module: Any, class_name: str, where: str) -> type:
    obj = getattr(module, class_name, None)
    if obj is None:
        found = sorted(
            n for n, v in vars(module).items() if inspect.isclass(v) and hasattr(v, "step")
        )
        hint = f" (classes with a step method there: {', '.join(found)})" if found else ""
        raise StrategyError(f"strategy class '{class_name}' not found in {where}{hint}")
    if not inspect.isclass(obj):
        raise StrategyError(f"strategy '{class_name}' in {where} is not a class")
    if not callable(getattr(obj, "step", None)):
        raise StrategyError(f"strategy class '{class_name}' in {where} has no step(obs) method")
    return obj


def read_strategy_file(text: str, base_dir: Path | None = None) -> tuple[Path, str, str]:
    """(absolute path, source text, class name) of a ``file.py:Class`` spec."""
    file_part, _, class_name = text.rpartition(":")
    if not class_name:
        raise StrategyError(f"strategy '{text}': name the class after the colon (file.py:Class)")
    path = Path(file_part).expanduser()
    if not path.is_absolute():
        path = (base_dir or Path.cwd()) / path
    if not path.is_file():
        raise StrategyError(f"strategy file '{file_part}' not found")
    try:
        source = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise StrategyError(f"strategy file '{file_part}' cannot be read: {exc}") from None
    return path.resolve(), source, class_name


def _load_module_class(value: str, what: str) -> type:
    module_name, _, class_name = value.partition(":")
    if not module_name or not class_name:
        raise StrategyError(f"strategy '{what}': expected module:Class, got '{value}'")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name and module_name.startswith(exc.name):
            raise StrategyError(f"strategy module '{module_name}' not found") from None
        raise StrategyError(
            f"strategy module '{module_name}' failed to import: {exc}{_user_location(exc)}"
        ) from None
    except (Exception, SystemExit) as exc:
        raise StrategyError(
            f"strategy module '{module_name}' failed to import: {type(exc).__name__}: {exc}"
            f"{_user_location(exc)}"
        ) from None
    return _class_of(module, class_name, f"module '{module_name}'")


def resolve_strategy(spec: str | type, base_dir: Path | None = None) -> type:
    """The strategy class ``spec`` names (a class is returned as it is)."""
    if isinstance(spec, type):
        if not callable(getattr(spec, "step", None)):
            raise StrategyError(f"strategy class '{spec.__name__}' has no step(obs) method")
        return spec
    if not isinstance(spec, str) or not spec.strip():
        raise StrategyError(f"a strategy must be a name or module:Class, got {spec!r}")
    text = spec.strip()
    if is_file_spec(text):
        path, source, class_name = read_strategy_file(text, base_dir)
        return load_class_from_source(source, str(path), class_name)
    if ":" in text:
        return _load_module_class(text, text)
    names = registered_strategies()
    if text not in names:
        raise StrategyError(
            f"unknown strategy '{text}' (choose from {', '.join(sorted(names))}, "
            "or give path/to/file.py:Class or package.module:Class)"
        )
    return _load_module_class(names[text], text)


def check_constructor(cls: type) -> None:
    """A one-line StrategyError unless ``cls`` can be called with one argument, the context
    (the run calls it; what the constructor itself raises is the run's strategy_error)."""
    try:
        inspect.signature(cls).bind(None)
    except TypeError as exc:
        raise StrategyError(
            f"strategy class '{cls.__name__}' cannot be constructed with a context: {exc} "
            "(define __init__(self, ctx))"
        ) from None
    except ValueError:
        pass  # no signature to inspect (a builtin): let the call decide


def build_strategy(cls: type, ctx: StrategyContext) -> Any:
    """An instance of ``cls`` built with ``ctx``; a failure is a one-line StrategyError."""
    check_constructor(cls)
    try:
        return cls(ctx)
    except Exception as exc:
        raise StrategyError(
            f"strategy class '{cls.__name__}' failed to construct: {type(exc).__name__}: {exc}"
            f"{_user_location(exc)}"
        ) from None
