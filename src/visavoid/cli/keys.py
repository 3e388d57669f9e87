"""Make CurveZMQ key pairs for the robot link: one for the robot agent ("server") and one
for a client, so that the link is encrypted and only known clients are obeyed.

Copy `server.key_secret` and the client's public `client.key` (into a folder of allowed
clients) to the robot; keep `client.key_secret` and the robot's public `server.key` on the
laptop. Secret files are readable by their owner only.

Example:
    visavoid keys --out ~/.visavoid/keys
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from visavoid.cli._args import opt
from visavoid.errors import OutputExistsError


@dataclass
class Config:
    out: Path = opt(Path("visavoid-keys"), "folder for the key files")
    force: bool = opt(False, "overwrite key files already in OUT")


def run(cfg: Config) -> dict[str, Path]:
    """Write the key pairs; return their paths."""
    from visavoid.robot.link import make_keys

    out = Path(cfg.out)
    existing = [p for p in ("server.key", "server.key_secret", "client.key", "client.key_secret")
                if (out / p).exists()]  # fmt: skip
    if existing and not cfg.force:
        raise OutputExistsError(
            f"{out} already holds {existing}; pass --force to replace them (clients holding "
            "the old keys will then be refused) or another --out."
        )
    paths = make_keys(out)
    for name, path in paths.items():
        print(f"{name:<14} {path}")
    print("robot: server.key_secret and the allowed clients' public keys; client: "
          "client.key_secret and server.key")  # fmt: skip
    return paths
