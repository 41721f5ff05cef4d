"""`snake simulate` (not built yet)."""

from __future__ import annotations

import typer


def register(app: typer.Typer) -> None:
    @app.command("simulate", help="(not built yet) see README.")
    def _cmd() -> None:
        typer.echo("snake simulate: not built yet in this version", err=True)
        raise typer.Exit(2)
