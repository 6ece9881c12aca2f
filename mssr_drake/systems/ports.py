"""What every LeafSystem of the diagram shares: reading an optional input port in one call."""


def eval_optional(port, context):
    """``port.Eval(context)``, or None when the port has no value (neither connected nor
    fixed). ``HasValue`` first: of a connected port it brings the source up to date, which
    the ``Eval`` after it then reads from the cache; of one that is not it is a flag read
    (0.5 µs), where the error ``Eval`` raises costs 150–300 µs to make and catch — at every
    update of every system with an optional port left unconnected, a tenth of the paper's
    closed loop."""
    if not port.HasValue(context):
        return None
    return port.Eval(context)
