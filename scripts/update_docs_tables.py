"""Rewrite the generated EnvConfig keyword tables in README.md and docs/architecture.md.

    .venv/bin/python scripts/update_docs_tables.py

The tables are drivesim.config.markdown_table(), from EnvConfig's fields; tests/test_env_config.py
fails when a copy differs from it.
"""

from pathlib import Path

from drivesim.config import update_docs

ROOT = Path(__file__).resolve().parent.parent
DOCS = ("README.md", "docs/architecture.md")

if __name__ == "__main__":
    for name in DOCS:
        path = ROOT / name
        path.write_text(update_docs(path.read_text(encoding="utf-8")), encoding="utf-8")
        print(f"updated {name}")
