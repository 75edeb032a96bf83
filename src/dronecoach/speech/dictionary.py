"""The domain dictionary: the phrasings a trainer may use for each command, per language.

Loaded from TOML (the shipped `dronecoach/data/commands.toml`, optionally merged with a
user's file), validated entry by entry so that a mistake is reported by where it is.
"""

from __future__ import annotations

import hashlib
import json
import re
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Literal

from dronecoach.core.actions import ACTION_NAMES, EVALUATION_NAMES
from dronecoach.errors import UserError

Kind = Literal["action", "evaluation"]
KINDS: tuple[str, ...] = ("action", "evaluation")
COMMANDS: tuple[str, ...] = ACTION_NAMES + EVALUATION_NAMES
_LANG_RE = re.compile(r"^[a-z]{2,3}([-_][A-Za-z0-9]+)*$")


def kind_of(command: str) -> Kind:
    """'action' for the 9 UAV commands, 'evaluation' for the 4 evaluative classes."""
    return "action" if command in ACTION_NAMES else "evaluation"


def index_of(command: str) -> int:
    """Index of a command within its kind (Action / Evaluation value)."""
    names = ACTION_NAMES if command in ACTION_NAMES else EVALUATION_NAMES
    return names.index(command)


def normalize_text(text: str) -> str:
    """Lower case, punctuation to spaces, runs of spaces collapsed (keeps accents)."""
    text = re.sub(r"[^\w\s']|_", " ", text.lower())
    return " ".join(text.split())


@dataclass(frozen=True)
class Dictionary:
    """phrases[lang][command] = tuple of phrasings; voices[lang] = espeak-ng voice."""

    phrases: dict[str, dict[str, tuple[str, ...]]]
    voices: dict[str, str]
    source: str

    @property
    def languages(self) -> tuple[str, ...]:
        return tuple(self.phrases)

    def entries(self, lang: str, kind: str | None = None) -> list[tuple[str, str]]:
        """(command, phrase) pairs of one language, in file order, optionally of one kind."""
        self.require(lang)
        return [
            (cmd, p)
            for cmd, ps in self.phrases[lang].items()
            if kind is None or kind_of(cmd) == kind
            for p in ps
        ]

    def words(self, lang: str) -> list[str]:
        """Distinct words of a language's phrases, sorted (the recogniser's vocabulary)."""
        return sorted({w for _, p in self.entries(lang) for w in p.split()})

    def require(self, lang: str) -> None:
        if lang not in self.phrases:
            raise UserError(
                f"unknown language {lang!r}; the dictionary ({self.source}) has "
                f"{', '.join(self.phrases)}"
            )

    def digest(self) -> str:
        """Content hash (for cache keys): changes when any phrase or voice changes."""
        blob = json.dumps([self.phrases, self.voices], sort_keys=True, ensure_ascii=False)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _read_toml(path: Path | None) -> tuple[dict, str]:
    if path is None:
        text = resources.files("dronecoach.data").joinpath("commands.toml").read_text("utf-8")
        return tomllib.loads(text), "built-in commands.toml"
    try:
        return tomllib.loads(Path(path).read_text("utf-8")), str(path)
    except FileNotFoundError:
        raise UserError(f"dictionary file {path} does not exist") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise UserError(f"dictionary file {path} is not valid TOML: {exc}") from None


def _merge(base: dict, extra: dict) -> dict:
    if extra.get("replace", False):
        return {k: v for k, v in extra.items() if k != "replace"}
    out = {"languages": dict(base.get("languages", {})), "commands": {}}
    for name, langs in base.get("commands", {}).items():
        out["commands"][name] = {k: list(v) for k, v in langs.items()}
    for key, value in extra.items():
        if key not in ("languages", "commands"):
            out[key] = value  # rejected by validation below, with its name
    if not isinstance(extra.get("languages", {}), dict) or not isinstance(
        extra.get("commands", {}), dict
    ):
        return extra
    out["languages"].update(extra.get("languages", {}))
    for name, langs in extra.get("commands", {}).items():
        if not isinstance(langs, dict):
            out["commands"][name] = langs
            continue
        merged = out["commands"].setdefault(name, {})
        for lang, phrases in langs.items():
            if isinstance(phrases, list) and isinstance(merged.get(lang), list):
                merged[lang] = merged[lang] + [p for p in phrases if p not in merged[lang]]
            else:
                merged[lang] = phrases
    return out


def _validate(raw: dict, source: str, known: dict | None = None) -> Dictionary:
    """Check every entry; `known` (languages of a base file) marks a partial, merged-on file
    whose entries are checked where they are written, completeness later."""

    def bad(where: str, what: str) -> UserError:
        return UserError(f"{source}: entry {where}: {what}")

    for key in raw:
        if key not in ("languages", "commands"):
            raise bad(key, "unknown top-level key; expected [languages.*] and [commands.*]")
    languages = raw.get("languages", {})
    if known is not None and isinstance(languages, dict):
        languages = {**known, **languages}
    if not isinstance(languages, dict) or not languages:
        raise bad("languages", "needs at least one [languages.LANG] table with espeak = VOICE")
    voices: dict[str, str] = {}
    for lang, spec in languages.items():
        if not _LANG_RE.match(lang):
            raise bad(f"languages.{lang}", "language codes look like 'en' or 'es'")
        if not isinstance(spec, dict) or not isinstance(spec.get("espeak"), str):
            raise bad(f"languages.{lang}", 'needs espeak = "VOICE" (e.g. "en-us", "es")')
        extra = set(spec) - {"espeak"}
        if extra:
            raise bad(f"languages.{lang}", f"unknown key(s) {', '.join(sorted(extra))}")
        voices[lang] = spec["espeak"]
    commands = raw.get("commands", {})
    if not isinstance(commands, dict):
        raise bad("commands", "must be tables [commands.NAME]")
    phrases: dict[str, dict[str, tuple[str, ...]]] = {lang: {} for lang in voices}
    for name, langs in commands.items():
        if name not in COMMANDS:
            raise bad(f"commands.{name}", f"unknown command; use one of {', '.join(COMMANDS)}")
        if not isinstance(langs, dict):
            raise bad(f"commands.{name}", "must map languages to lists of phrasings")
        for lang, items in langs.items():
            where = f"commands.{name}.{lang}"
            if lang not in voices:
                raise bad(where, f"language {lang!r} has no [languages.{lang}] table")
            if not isinstance(items, list) or not items:
                raise bad(where, "must be a non-empty list of phrasings")
            cleaned = []
            for i, item in enumerate(items):
                if not isinstance(item, str) or not normalize_text(item):
                    raise bad(f"{where}[{i}]", f"phrasing {item!r} is not a non-empty text")
                cleaned.append(normalize_text(item))
            phrases[lang][name] = tuple(dict.fromkeys(cleaned))
    if known is not None:
        return Dictionary(phrases, voices, source)
    for lang in voices:
        missing = [c for c in COMMANDS if c not in phrases[lang]]
        if missing:
            raise bad(
                f"commands.*.{lang}", f"no phrasing for {', '.join(missing)} in language {lang}"
            )
        phrases[lang] = {c: phrases[lang][c] for c in COMMANDS}
        for kind in KINDS:
            owner: dict[str, str] = {}
            for cmd in COMMANDS:
                if kind_of(cmd) != kind:
                    continue
                for p in phrases[lang][cmd]:
                    if p in owner:
                        raise bad(
                            f"commands.{cmd}.{lang}",
                            f"phrasing {p!r} already belongs to {owner[p]}",
                        )
                    owner[p] = cmd
    return Dictionary(phrases, voices, source)


def load_dictionary(path: str | Path | None = None) -> Dictionary:
    """The built-in dictionary, merged with the user's TOML file at `path` if given."""
    base, source = _read_toml(None)
    if path is not None:
        extra, source = _read_toml(Path(path))
        if not extra.get("replace", False):
            _validate(extra, source, known=base["languages"])
        base = _merge(base, extra)
    return _validate(base, source)
