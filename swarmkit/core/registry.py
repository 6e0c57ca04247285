"""Registries of interchangeable plugins: dynamics, sensors, reward terms, worlds, ...

A plugin is a class with a nested dataclass ``Params`` registered under a name:

    @DYNAMICS.register("quadrotor")
    class Quadrotor:
        @dataclass
        class Params: ...
        def __init__(self, params: Params, **context): ...

Configs pick plugins by that name. Third-party packages register theirs through entry
points in the groups ``swarmkit.<kind>`` (``swarmkit.dynamics`` ...), loaded the first
time a registry is queried, so they are used from a config without editing swarmkit.
"""

from __future__ import annotations

import dataclasses
import importlib
import pkgutil
import types
import typing
import warnings
from collections.abc import Callable, Iterator, Mapping
from importlib import metadata
from typing import Any, Generic, TypeVar

from swarmkit.core.errors import ConfigError, ParamError

T = TypeVar("T")


def _package_of(obj: Any) -> str:
    module = getattr(obj, "__module__", "") or ""
    top = module.split(".")[0]
    try:
        dists = metadata.packages_distributions().get(top)
    except Exception:  # pragma: no cover - metadata of broken installs
        dists = None
    return dists[0] if dists else top


class Registry(Generic[T]):
    """A name -> plugin class mapping for one kind of plugin."""

    def __init__(self, kind: str, group: str, builtin_package: str | None = None) -> None:
        self.kind = kind
        self.group = group
        # Every public module of this package is imported when the registry is first
        # queried, so a new built-in plugin is one new file and nothing else.
        self._builtin_package = builtin_package
        self._plugins: dict[str, type[T]] = {}
        self._sources: dict[str, str] = {}
        self._loaded = False

    # -- registration ------------------------------------------------------------------
    def register(self, name: str) -> Callable[[type[T]], type[T]]:
        """Class decorator that registers a plugin under ``name``."""

        def decorator(cls: type[T]) -> type[T]:
            if name in self._plugins and self._plugins[name] is not cls:
                warnings.warn(
                    f"{self.kind} plugin {name!r} from {cls.__module__} replaces "
                    f"the one from {self._plugins[name].__module__}",
                    stacklevel=2,
                )
            params = getattr(cls, "Params", None)
            if params is None or not dataclasses.is_dataclass(params):
                raise TypeError(f"{self.kind} plugin {name!r} needs a nested dataclass `Params`")
            self._plugins[name] = cls
            self._sources[name] = _package_of(cls)
            cls.plugin_name = name  # type: ignore[attr-defined]
            return cls

        return decorator

    def _load(self) -> None:
        if self._loaded:
            return
        self._loaded = True
        if self._builtin_package:
            package = importlib.import_module(self._builtin_package)
            for info in pkgutil.iter_modules(package.__path__):
                if not info.name.startswith("_"):
                    importlib.import_module(f"{self._builtin_package}.{info.name}")
        for ep in metadata.entry_points(group=self.group):
            if ep.name in self._plugins:
                continue
            try:
                obj = ep.load()
            except Exception as exc:
                raise ConfigError(
                    f"{self.kind} plugin {ep.name!r} from entry point {ep.value!r} "
                    f"failed to load: {exc}"
                ) from exc
            if ep.name not in self._plugins:
                # The module may register itself under its own name; if it did not,
                # register the loaded class under the entry point's name.
                self.register(ep.name)(obj)

    # -- queries -----------------------------------------------------------------------
    def names(self) -> list[str]:
        self._load()
        return sorted(self._plugins)

    def __contains__(self, name: object) -> bool:
        self._load()
        return name in self._plugins

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def source(self, name: str) -> str:
        """The distribution (package) a plugin came from."""
        self.get(name)
        return self._sources[name]

    def get(self, name: str) -> type[T]:
        self._load()
        try:
            return self._plugins[name]
        except KeyError:
            allowed = ", ".join(self.names()) or "(none registered)"
            raise ConfigError(
                f"unknown {self.kind} plugin {name!r}; registered {self.kind} plugins: {allowed}"
            ) from None

    def build(self, name: str, params: Mapping[str, Any] | None, where: str, **context: Any) -> T:
        """Instantiate plugin ``name`` with validated ``params``.

        ``where`` is the config path of the params (``dynamics``, ``reward.separation``),
        used to name the offending key in errors.
        """
        cls = self.get(name)
        p = make_params(cls.Params, params or {}, where)  # type: ignore[attr-defined]
        try:
            return cls(p, **context)
        except ParamError as exc:
            raise ConfigError(f"{where}.{exc}") from exc


# -- params --------------------------------------------------------------------------


def make_params(params_cls: type, values: Mapping[str, Any], where: str) -> Any:
    """Build the dataclass ``params_cls`` from a mapping, checking names and types.

    Unknown keys, missing required keys, values of the wrong type and values that fail
    the dataclass's own ``__post_init__`` checks all raise :class:`ConfigError` naming
    ``<where>.<key>`` and the value.
    """
    fields = {f.name: f for f in dataclasses.fields(params_cls) if f.init}
    hints = typing.get_type_hints(params_cls)
    unknown = [k for k in values if k not in fields]
    if unknown:
        key = unknown[0]
        allowed = ", ".join(fields) or "(no parameters)"
        raise ConfigError(f"{where}.{key}: unknown parameter; allowed: {allowed}")
    kwargs: dict[str, Any] = {}
    for key, value in values.items():
        kwargs[key] = _coerce(value, hints[key], f"{where}.{key}")
    missing = [
        n
        for n, f in fields.items()
        if n not in kwargs
        and f.default is dataclasses.MISSING
        and f.default_factory is dataclasses.MISSING  # type: ignore[misc]
    ]
    if missing:
        raise ConfigError(f"{where}.{missing[0]}: required parameter is missing")
    try:
        return params_cls(**kwargs)
    except ParamError as exc:
        raise ConfigError(f"{where}.{exc}") from exc


def _describe(tp: Any) -> str:
    if tp is float:
        return "a number"
    if tp is int:
        return "an integer"
    if tp is bool:
        return "true or false"
    if tp is str:
        return "a string"
    return str(tp).replace("typing.", "")


def _coerce(value: Any, tp: Any, key: str) -> Any:
    """Convert a plain config value to annotation ``tp`` or raise ConfigError."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)

    def fail(allowed: str) -> typing.NoReturn:
        raise ConfigError(f"{key}={value!r}: expected {allowed}")

    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        given = [a for a in args if a is not type(None)]
        if len(given) == 1 and dataclasses.is_dataclass(given[0]):
            # An optional group of parameters: its own error names the key inside it.
            return _coerce(value, given[0], key)
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(value, arg, key)
            except ConfigError as exc:
                errors.append(exc)
        fail(" or ".join(_describe(a) for a in args))
    if origin is typing.Literal:
        if value in args:
            return value
        fail("one of " + ", ".join(repr(a) for a in args))
    if tp is bool:
        if isinstance(value, bool):
            return value
        fail("true or false")
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            fail("an integer")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            fail("a number")
        return float(value)
    if tp is str:
        # Names such as track "3" arrive from the command line as integers.
        if isinstance(value, int) and not isinstance(value, bool):
            return str(value)
        if not isinstance(value, str):
            fail("a string")
        return value
    if origin in (tuple, list):
        if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)):
            fail(f"a list ({_describe(tp)})")
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(value) != len(args):
                fail(f"a list of {len(args)} values")
            items = [_coerce(v, a, f"{key}[{i}]") for i, (v, a) in enumerate(zip(value, args))]
        else:
            item_tp = args[0] if args else Any
            items = [_coerce(v, item_tp, f"{key}[{i}]") for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if origin is dict or tp is dict:
        if not isinstance(value, Mapping):
            fail("a mapping")
        return dict(value)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, Mapping):
            fail("a mapping")
        return make_params(tp, value, key)
    return value


# -- the registries --------------------------------------------------------------------

DYNAMICS: Registry[Any] = Registry("dynamics", "swarmkit.dynamics", "swarmkit.dynamics")
SENSORS: Registry[Any] = Registry("sensor", "swarmkit.sensors", "swarmkit.sensors")
REWARDS: Registry[Any] = Registry("reward", "swarmkit.rewards", "swarmkit.rewards")
WORLDS: Registry[Any] = Registry("world", "swarmkit.worlds", "swarmkit.worlds")
RESETS: Registry[Any] = Registry("reset", "swarmkit.resets", "swarmkit.resets")
CONTROLLERS: Registry[Any] = Registry("controller", "swarmkit.controllers", "swarmkit.controllers")

REGISTRIES: dict[str, Registry[Any]] = {
    "dynamics": DYNAMICS,
    "sensor": SENSORS,
    "reward": REWARDS,
    "world": WORLDS,
    "reset": RESETS,
    "controller": CONTROLLERS,
}


def add_registry(key: str, registry: Registry[Any]) -> Registry[Any]:
    """Add a registry of another plugin kind (reset strategies, controllers, ...)."""
    REGISTRIES[key] = registry
    return registry
