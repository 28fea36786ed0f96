"""The run pipeline as a library: :func:`reproduce` and :func:`run` write what ``pmarm reproduce``
and ``pmarm run`` write (results files, figures, tables) and return it as a :class:`RunResult`.

Modules: ``api`` (the two functions and their result), ``plan`` (what a new or resumed run will
do), ``runner`` (one folder's controllers side by side), ``folders`` (output folders and
results files, checked), ``resources`` (memory and disk, estimated), ``interrupt`` (Ctrl-C on
the command line).
"""

from .api import RunResult, reproduce, resume_command, run

__all__ = ["reproduce", "run", "RunResult", "resume_command"]
