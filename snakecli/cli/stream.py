"""`snake stream` (not built yet)."""

from __future__ import annotations

import typer


def register(app: typer.Typer) -> None:
    @app.command("stream", help="(not built yet) see README.")
    def _cmd() -> None:
        typer.echo("snake stream: not built yet in this version", err=True)
        raise typer.Exit(2)
