"""`snake plan` (being built)."""

from __future__ import annotations

import typer


def register(app: typer.Typer) -> None:
    @app.command("plan", help="Plan a path (being built).")
    def _cmd() -> None:
        typer.echo("snake plan: not built yet", err=True)
        raise typer.Exit(2)
