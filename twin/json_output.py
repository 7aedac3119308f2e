"""The one way JSON leaves yumi-cell, printed or written: strict JSON (RFC 8259).

Python's json writes NaN and ±inf as the non-JSON tokens NaN and Infinity; here they are refused, so
a value that can be undefined must be None (null) where it is computed.
"""

import json


def json_text(value: object, indent: int | None = None) -> str:
    """`value` as strict JSON; ValueError on a NaN or infinite float."""
    return json.dumps(value, indent=indent, allow_nan=False)
