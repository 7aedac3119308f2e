"""User-facing errors: each carries one line that names the file and the offending element."""


class YumiCellError(Exception):
    """An error caused by the user's input; the CLI prints its message on one line and exits 2."""

    def __init__(self, message: str) -> None:
        super().__init__(" ".join(message.split()))

    def __reduce__(self) -> tuple:
        # Rebuilt from the finished message, not by calling __init__ again: the subclasses'
        # __init__ take other arguments than args holds, and pickle (worker processes, Ray) would fail.
        return _rebuild, (type(self), str(self)), self.__dict__ or None


def _rebuild(cls: type[YumiCellError], message: str) -> YumiCellError:
    error = cls.__new__(cls)
    Exception.__init__(error, message)
    return error


class InputFileError(YumiCellError):
    """A problem in one input file, at one element of it (a cell, a table, a key) when known."""

    def __init__(self, path: object, message: str, element: str | None = None) -> None:
        where = f"{path}: {element}: " if element else f"{path}: "
        super().__init__(where + message)


class WorkflowError(InputFileError):
    """A draw.io workflow that cannot be compiled."""


class DurationsError(InputFileError):
    """A durations table that is malformed or does not cover the workflow."""


class InadmissibleActionError(YumiCellError):
    """An action that the MDP does not admit in the current state."""


class OutputFileError(YumiCellError):
    """An output that must not or cannot be written; the message names the file the user gave."""

    def __init__(self, path: object, message: str) -> None:
        super().__init__(f"{path}: {message}")
