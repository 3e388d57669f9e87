"""List the registered worlds with a one-line description each.

Example:
    visavoid worlds
    visavoid worlds --kind outdoor
"""

from __future__ import annotations

from dataclasses import dataclass

from visavoid.cli._args import opt
from visavoid.sim.worlds import registry


@dataclass
class Config:
    kind: str | None = opt(
        None, "only worlds of this kind", choices=["indoor", "course", "outdoor"]
    )


def run(cfg: Config) -> list[str]:
    """Print one line per world (name, kind, options, description); return the names."""
    rows = [e for e in registry().values() if cfg.kind is None or e.kind == cfg.kind]
    width = max(len(e.name) for e in rows)
    for e in rows:
        options = " ".join(f"[{k}: {'|'.join(map(str, v))}]" for k, v in e.options.items())
        print(
            f"{e.name:<{width}}  {e.kind:<7}  {e.description}" + (f"  {options}" if options else "")
        )
    return [e.name for e in rows]
