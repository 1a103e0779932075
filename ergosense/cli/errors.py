"""One line for a bad command line: ``ergosense: error: <what was wrong and what was expected>``.

Hydra's composition errors (unknown key, wrong type, unknown group option, bad override syntax)
and the library's ``ValueError``/``TypeError`` messages are condensed to one line; a key that
moved names its new place. ``HYDRA_FULL_ERROR=1`` keeps the full traceback instead.
"""

from __future__ import annotations

import re

from omegaconf import OmegaConf
from omegaconf.errors import ConfigAttributeError, ConfigKeyError, ValidationError

from ..experiment.config import MOVED_KEYS


def _first_line(text: str) -> str:
    return next((line.strip() for line in str(text).splitlines() if line.strip()), "")


def moved_key(overrides) -> str | None:
    """The message for the first override that uses a moved key, if any."""
    for item in overrides:
        key = str(item).partition("=")[0].lstrip("+~")
        if key in MOVED_KEYS:
            return (f"{key} is now {MOVED_KEYS[key]} (write "
                    f"{MOVED_KEYS[key]}={str(item).partition('=')[2]})")
    return None


def _keys_under(full_key: str) -> list[str]:
    """The schema's keys beside ``full_key`` (for 'expected one of')."""
    from ..experiment.schema import Config

    node = OmegaConf.structured(Config)
    for part in full_key.split(".")[:-1]:
        node = node.get(part) if OmegaConf.is_dict(node) else None
        if node is None:
            return []
    return sorted(node.keys()) if OmegaConf.is_dict(node) else []


def describe(err: BaseException, overrides=()) -> str:
    """A one-line description of ``err`` (module docstring)."""
    moved = moved_key(overrides)
    name = type(err).__name__
    cause = err.__cause__ or err.__context__
    if name == "MissingConfigException":
        found = re.search(r"Could not find '([^/']+)/([^']+)'", str(err))
        options = re.findall(r"^\t(\S+)$", str(err), flags=re.M)
        if found:
            return (f"unknown {found.group(1)} {found.group(2)!r}; expected one of "
                    f"{sorted(options)}")
        return _first_line(err)
    if name in ("ConfigCompositionException", "OverrideParseException"):
        if moved:
            return moved
        if isinstance(cause, ConfigAttributeError | ConfigKeyError):
            key = getattr(cause, "full_key", None) or ""
            expected = _keys_under(key) if key else []
            hint = f"; expected one of {expected}" if expected else ""
            return f"unknown config key {key!r}{hint}"
        if isinstance(cause, ValidationError):
            key = getattr(cause, "full_key", "")
            text = f"{key}: {_first_line(cause)}"
            if "is not a ListConfig, list or tuple" in text:  # a list key given one value
                given = next((o.split("=", 1)[1] for o in overrides
                              if o.split("=", 1)[0].lstrip("+~") == key and "=" in o), "...")
                hint = f"{key}=[{given}]"
                if "," in given:  # a sweep over lists, or one list of these values
                    hint = (f"{key}=" + ",".join(f"[{v}]" for v in given.split(","))
                            + f" (a sweep over one-value lists) or {key}=[{given}] (one list)")
                text = f"{text.rstrip('.')}; expected a list in brackets: {hint}"
            return text
        return _first_line(err)
    if isinstance(err, ValidationError | ConfigKeyError | ConfigAttributeError):
        key = getattr(err, "full_key", "")
        return f"{key}: {_first_line(err)}" if key else _first_line(err)
    text = _first_line(err) or name
    return text if isinstance(err, ValueError | TypeError | OSError) else f"{name}: {text}"
