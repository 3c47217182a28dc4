"""Switch params.yaml to a profile (paper: the paper's network and schedule; cpu: the default).

Only the keys the profile names change; comments, quotes and every other key stay. `wganvo
profile` alone lists the profiles in profiles/.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from stages._common import ParamsOption, echo, stage


@stage
def main(
    name: Annotated[str | None, typer.Argument(help="profile name (profiles/NAME.yaml) or a YAML file")] = None,
    params: ParamsOption = Path("params.yaml"),
    dry_run: Annotated[bool, typer.Option("--dry-run/--no-dry-run", help="show the changes, write nothing")] = False,
) -> None:
    from wganvo.profiles import apply_profile, available_profiles, profile_path, read_profile

    if name is None:
        names = available_profiles(params)
        echo("profiles: " + (", ".join(names) if names else "none (profiles/*.yaml)"))
        return
    path = profile_path(name, params)
    changes = apply_profile(params, read_profile(path), dry_run=dry_run)
    if not changes:
        echo(f"{params}: already on profile {name} ({path})")
        return
    for c in changes:
        echo(f"  {c.key}: {c.old!r} -> {c.new!r}")
    verb = "would change" if dry_run else "changed"
    echo(f"{params}: {verb} {len(changes)} key(s) to profile {name} ({path})")
