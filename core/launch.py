"""Launch files: YAML that says which plugins run, with which params, wired to which keys.

    name: demo
    namespace: demo                 # every key of the run lives under it
    bus: {listen: [tcp/127.0.0.1:7447]}
    hosts:                          # other computers, each running `sojourn agent --name NAME`
      mast: {connect: [tcp/10.0.0.2:7447]}
    clock: wall                     # or sim: follow the `clock` key
    args: {rate: 10}                # defaults for ${rate}; `sojourn launch --arg rate=5`
    include:
      - file: sensors.yaml          # relative to this file
        args: {lidar_hz: 5}
    plugins:
      - name: scanner
        plugin: synthetic_scan      # an entry point of the sojourn.plugins group
        params: {rate_hz: "${rate}"}
        remap: {scan: lidar/scan}   # input/output name -> key
        env: {OMP_NUM_THREADS: "2"}   # every plugin has one thread per library (core/threads.py)
        host: mast                  # run it on that computer (default: where the launcher runs)
        respawn: false
        required: false

Every error names the file, line and field, e.g.
``launch/demo.yaml:12:18: plugins[0].params.rate_hz: Input should be greater than 0``.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from sojourn.core import bus, registry
from sojourn.core.config import ConfigError, Loc, Positions, load_yaml
from sojourn.core.bus import DEFAULT_NAMESPACE, BusConfig, check_name
from sojourn.core.params import apply_assignments



class LaunchError(ConfigError):
    """A launch file that cannot be used; the message has one ``file:line:col: field: reason`` per problem."""


class PluginSpec(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: str = Field(description="unique node name in the run; also its log prefix")
    plugin: str = Field(description="entry-point id (see `sojourn list plugins`) or module:Class")
    params: dict[str, Any] = Field(default_factory=dict, description="validated by the plugin's Params model")
    remap: dict[str, str] = Field(default_factory=dict, description="input/output name -> key")
    env: dict[str, str] = Field(default_factory=dict, description="extra environment variables")
    respawn: bool = Field(False, description="restart the plugin when it exits")
    respawn_delay_s: float = Field(1.0, ge=0, description="wait before a restart")
    required: bool = Field(False, description="when it exits, the whole run ends")
    clock: Literal["wall", "sim"] | None = Field(None, description="this plugin's clock, if not the run's "
                                                 "(a simulator that is the source of sim time runs on wall time)")
    host: str | None = Field(None, description="a computer of `hosts:` whose agent runs this plugin "
                             "(default: the launcher's computer, no agent needed)")

    @field_validator("name")
    @classmethod
    def _name(cls, v: str) -> str:
        return bus.check_name(v, "plugin name")

    @field_validator("env", mode="before")
    @classmethod
    def _env_strings(cls, v: Any) -> Any:
        return {k: str(x) for k, x in v.items()} if isinstance(v, dict) else v


class HostSpec(BaseModel):
    """A computer of the rover that runs `sojourn agent --name NAME` (see docs/deployment.md)."""

    model_config = ConfigDict(extra="forbid")
    connect: list[str] = Field(default_factory=list, description="endpoints of its agent the launcher connects to; "
                               "empty when the agent connects to the launcher instead")
    timeout_s: float = Field(10.0, gt=0, description="how long the launcher waits for the agent to answer at start")


class IncludeSpec(BaseModel):
    model_config = ConfigDict(extra="forbid")
    file: str = Field(description="launch file to include, relative to the including file")
    args: dict[str, Any] = Field(default_factory=dict, description="overrides of the included file's args")


class LaunchFile(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: str = Field("launch", description="name of the run, shown in logs and the summary")
    namespace: str = Field(DEFAULT_NAMESPACE, description="prefix of every key of the run")
    bus: BusConfig = Field(default_factory=BusConfig)
    hosts: dict[str, HostSpec] = Field(default_factory=dict, description="other computers, by name, each with an agent")
    clock: Literal["wall", "sim"] = Field("wall", description="wall time, or sim time from the `clock` key")
    args: dict[str, Any] = Field(default_factory=dict, description="defaults of ${name} substitutions")
    include: list[IncludeSpec] = Field(default_factory=list)
    plugins: list[PluginSpec] = Field(default_factory=list)
    sigint_timeout_s: float = Field(5.0, ge=0, description="on shutdown, wait this long after SIGINT before SIGTERM")
    sigterm_timeout_s: float = Field(3.0, ge=0, description="then this long after SIGTERM before SIGKILL")
    startup_timeout_s: float = Field(30.0, gt=0, description="every plugin must be up within this")

    @field_validator("namespace")
    @classmethod
    def _namespace(cls, v: str) -> str:
        for part in v.split("/"):
            check_name(part, "namespace")
        return v

    @field_validator("hosts")
    @classmethod
    def _host_names(cls, v: dict[str, HostSpec]) -> dict[str, HostSpec]:
        for name in v:
            check_name(name, "host name")
        return v


@dataclass
class Launch:
    """A launch file with its includes merged, substitutions done and params validated."""

    spec: LaunchFile
    path: Path
    sources: dict[str, str] = field(default_factory=dict)  # plugin name -> "file:line"


# -- substitution ----------------------------------------------------------------------------

_VAR = re.compile(r"\$\{([^}]*)\}")


def _substitute(value: Any, args: dict[str, Any], file_dir: Path, loc: Loc, where: Positions) -> Any:
    if isinstance(value, dict):
        return {k: _substitute(v, args, file_dir, loc + (k,), where) for k, v in value.items()}
    if isinstance(value, list):
        return [_substitute(v, args, file_dir, loc + (i,), where) for i, v in enumerate(value)]
    if not isinstance(value, str) or "${" not in value:
        return value

    def lookup(expr: str) -> Any:
        expr = expr.strip()
        if expr == "dir":
            return str(file_dir)
        if expr.startswith("env:"):
            name, _, default = expr[4:].partition(":-")
            if name in os.environ:
                return os.environ[name]
            if _ or default:
                return default
            raise LaunchError(where.error(loc, f"environment variable {name!r} is not set (use ${{env:{name}:-default}})"))
        if expr in args:
            return args[expr]
        known = ", ".join(sorted(args)) or "none declared"
        raise LaunchError(where.error(loc, f"unknown substitution ${{{expr}}}; args: {known}; also ${{dir}}, ${{env:NAME}}"))

    whole = _VAR.fullmatch(value)
    if whole:  # "${rate}" keeps the argument's type
        return lookup(whole.group(1))
    return _VAR.sub(lambda m: str(lookup(m.group(1))), value)


# -- loading ---------------------------------------------------------------------------------

def load_launch(path: str | Path, args: dict[str, Any] | None = None, overrides: list[str] | None = None,
                check_params: bool = True) -> Launch:
    """Load, merge includes, substitute ``${...}``, apply ``--set plugin.param=value`` overrides,
    and validate everything (the launch schema and each plugin's Params)."""
    path = Path(path).resolve()
    where = Positions()
    spec, sources = _load_tree(path, dict(args or {}), where, stack=())
    for text in overrides or []:
        name, _, rest = text.partition(".")
        target = next((p for p in spec.plugins if p.name == name), None)
        if target is None or not rest:
            raise LaunchError(f"--set {text}: expected PLUGIN.PARAM=VALUE with PLUGIN one of "
                              f"{', '.join(p.name for p in spec.plugins)}")
        apply_assignments(target.params, [rest])
    _check_hosts(spec, where)
    if check_params:
        _check_params(spec, where)
    return Launch(spec=spec, path=path, sources=sources)


def _load_tree(path: Path, args: dict[str, Any], where: Positions, stack: tuple[Path, ...]) -> tuple[LaunchFile, dict[str, str]]:
    if path in stack:
        raise LaunchError(f"{path}: include cycle: {' -> '.join(str(p) for p in stack + (path,))}")
    try:
        data, locs = load_yaml(path, "launch")
    except ConfigError as e:
        raise LaunchError(str(e)) from None
    offset = len([loc for loc in where.entries if len(loc) == 2 and loc[0] == "plugins"])
    local = Positions()
    local.add(path, locs)
    declared = data.get("args") if isinstance(data.get("args"), dict) else {}
    merged_args = {**declared, **args}
    data = {k: (_substitute(v, merged_args, path.parent, (k,), local) if k != "args" else v) for k, v in data.items()}
    try:
        spec = LaunchFile.model_validate(data)
    except ValidationError as e:
        raise LaunchError(local.errors(e)) from None
    where.add(path, locs, lambda loc: ("plugins", loc[1] + offset) + loc[2:] if loc[:1] == ("plugins",) and len(loc) > 1 else (loc if not stack else None))
    sources = {p.name: f"{path}:{locs.get(('plugins', i), (0, 0))[0]}" for i, p in enumerate(spec.plugins)}
    for i, inc in enumerate(spec.include):
        child_path = (path.parent / inc.file).resolve()
        if not child_path.exists():
            raise LaunchError(local.error(("include", i, "file"), f"no such file {child_path}"))
        child, child_sources = _load_tree(child_path, inc.args, where, stack + (path,))
        for p in child.plugins:
            if p.name in sources:
                raise LaunchError(f"{child_sources[p.name]}: plugin name {p.name!r} is already used at {sources[p.name]}")
        spec.plugins.extend(child.plugins)
        for name, host in child.hosts.items():
            spec.hosts.setdefault(name, host)
        sources.update(child_sources)
    names = [p.name for p in spec.plugins]
    for name in {n for n in names if names.count(n) > 1}:
        raise LaunchError(where.error(("plugins", names.index(name), "name"), f"plugin name {name!r} is used twice"))
    return spec, sources


def _check_hosts(spec: LaunchFile, where: Positions) -> None:
    declared = ", ".join(sorted(spec.hosts)) or "none declared"
    problems = [where.error(("plugins", i, "host"), f"unknown host {p.host!r}; hosts: {declared} "
                            f"(declare it under `hosts:`, e.g. hosts: {{{p.host}: {{connect: [tcp/ADDRESS:7447]}}}})")
                for i, p in enumerate(spec.plugins) if p.host is not None and p.host not in spec.hosts]
    if problems:
        raise LaunchError("\n".join(problems))


def _check_params(spec: LaunchFile, where: Positions) -> None:
    problems = []
    for i, p in enumerate(spec.plugins):
        try:
            cls = registry.load(p.plugin)
        except (registry.PluginNotFound, ImportError, AttributeError) as e:
            problems.append(where.error(("plugins", i, "plugin"), str(e)))
            continue
        try:
            cls.Params.model_validate(p.params)
        except ValidationError as e:
            problems += [where.error(("plugins", i, "params") + tuple(err["loc"]), err["msg"]) for err in e.errors()]
        ports = set(cls.inputs) | set(cls.outputs)
        for port in set(p.remap) - ports:
            problems.append(where.error(("plugins", i, "remap", port),
                                        f"{p.plugin} has no input or output {port!r}; it has {', '.join(sorted(ports)) or 'none'}"))
    if problems:
        raise LaunchError("\n".join(problems))
