"""Write one benchmark's section of docs/performance.md between its markers.

Each benchmark owns a section delimited by ``<!-- NAME:start -->`` and ``<!-- NAME:end -->``;
rewriting one section leaves the others as they are.
"""

from __future__ import annotations

import platform
import re
from pathlib import Path

DOC = Path(__file__).resolve().parents[1] / "docs" / "performance.md"

HEADER = """# Performance

Measured on this project's reference machine (2 cores, 24 GiB, no GPU) by the scripts in
`benchmarks/`. Each section says the command that produced it; rerun it to refresh.
"""


def machine() -> str:
    """A one-line description of the machine the numbers come from."""
    import os

    cpu = platform.processor() or platform.machine()
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}"


def write_section(name: str, body: str, doc: Path = DOC) -> None:
    """Replace (or append) section ``name`` of ``doc`` with ``body``."""
    start, end = f"<!-- {name}:start -->", f"<!-- {name}:end -->"
    block = f"{start}\n{body.strip()}\n{end}"
    text = doc.read_text("utf-8") if doc.is_file() else HEADER
    pattern = re.compile(re.escape(start) + r".*?" + re.escape(end), re.S)
    text = (
        pattern.sub(lambda _: block, text)
        if pattern.search(text)
        else f"{text.rstrip()}\n\n{block}\n"
    )
    doc.parent.mkdir(parents=True, exist_ok=True)
    doc.write_text(text, "utf-8")
