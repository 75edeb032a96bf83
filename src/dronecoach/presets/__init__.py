"""Built-in experiment presets: one TOML file each, named after the file."""

from importlib import resources

PRESETS: tuple[str, ...] = tuple(
    sorted(
        p.name.removesuffix(".toml")
        for p in resources.files(__name__).iterdir()
        if p.name.endswith(".toml")
    )
)
