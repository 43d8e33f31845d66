"""Plugin discovery through the ``sojourn.plugins`` entry-point group.

A third-party package makes its plugins available by declaring, in its pyproject.toml::

    [project.entry-points."sojourn.plugins"]
    my_driver = "my_package.driver:MyDriver"
"""

from __future__ import annotations

from importlib.metadata import entry_points

from sojourn.core.plugin import Plugin

GROUP = "sojourn.plugins"


class PluginNotFound(LookupError):
    pass


def available() -> dict[str, str]:
    """Plugin id -> ``module:Class``, sorted."""
    return {ep.name: ep.value for ep in sorted(entry_points(group=GROUP), key=lambda e: e.name)}


def load(plugin_id: str) -> type[Plugin]:
    """The plugin class for an entry-point id, or for ``package.module:Class``."""
    if ":" in plugin_id:
        from importlib import import_module
        module, _, attr = plugin_id.partition(":")
        cls = getattr(import_module(module), attr)
    else:
        matches = [ep for ep in entry_points(group=GROUP) if ep.name == plugin_id]
        if not matches:
            known = ", ".join(available()) or "none installed"
            raise PluginNotFound(f"no plugin {plugin_id!r}; available: {known}")
        cls = matches[0].load()
    if not (isinstance(cls, type) and issubclass(cls, Plugin)):
        raise PluginNotFound(f"{plugin_id!r} is {cls!r}, not a sojourn Plugin subclass")
    return cls
