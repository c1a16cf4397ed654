"""Reading the project's CSV tables with one-line errors (truth files, run folders)."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence, Union

import pandas as pd


def require_columns(df: pd.DataFrame, columns: Sequence[str], what: str) -> None:
    """Raise a one-line ``ValueError`` naming the columns ``df`` lacks (and those it has)."""
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise ValueError(f"{what} lacks column(s) {', '.join(missing)}; has {', '.join(map(str, df.columns))}")


def read_csv_checked(path: Union[str, Path], columns: Sequence[str], what: str) -> pd.DataFrame:
    """Read a CSV file and check it has ``columns``.

    A file with no data at all reads as an empty table with those columns.  Errors are one line:
    ``FileNotFoundError`` for a missing file, ``ValueError`` for an unreadable one or missing columns.

    >>> read_csv_checked("/nonexistent.csv", ["frame"], "tracks")
    Traceback (most recent call last):
    ...
    FileNotFoundError: tracks file not found: /nonexistent.csv
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{what} file not found: {path}")
    try:
        df = pd.read_csv(path)
    except pd.errors.EmptyDataError:
        df = pd.DataFrame(columns=list(columns))
    except (pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise ValueError(f"{what} file {path} is not a readable CSV: {str(exc).splitlines()[0]}") from None
    require_columns(df, columns, f"{what} file {path}")
    return df
