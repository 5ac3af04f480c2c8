"""The one error type of the recording package."""


class BagError(ValueError):
    """A bag that cannot be written or read; the message names the file and the fault."""


class BagWriteError(BagError):
    """Writing a bag failed (full disk, I/O error): it ends at its last complete chunk.

    ``reason`` is the system's word for it ('No space left on device').
    """

    def __init__(self, message: str, reason: str = ''):
        super().__init__(message)
        self.reason = reason
