"""Readers that turn each dataset's files into `Recording`s in the wire convention."""

from ionet.core.readers.discover import DEFAULT_DATA, find_recordings, load_recording
from ionet.core.readers.user import read_user_file

__all__ = ["DEFAULT_DATA", "find_recordings", "load_recording", "read_user_file"]
