"""What every LeafSystem of the diagram shares: reading an optional input port in one call."""

_NOT_CONNECTED = "is not connected"


def eval_optional(port, context):
    """``port.Eval(context)``, or None when the port has no value (neither connected nor
    fixed). One call where ``HasValue`` then ``Eval`` would be two: ``HasValue`` of a
    connected port evaluates its source too, and the hot paths ask at every update."""
    try:
        return port.Eval(context)
    except RuntimeError as e:
        if _NOT_CONNECTED in str(e):
            return None
        raise
