"""The observation/action layout as vfaug's MCAP metadata records it, for the reader checks."""


def fields(spec):
    """`name:len,...` (the `observation_fields` / `action_fields` metadata) as (name, len)."""
    return [(n, int(l)) for n, l in (x.split(":") for x in spec.split(","))]


def flat(msg, spec):
    """A decoded ROS 2 message's fields, in layout order, as one flat list."""
    row = []
    for name, n in spec:
        v = getattr(msg, name)
        row.extend(list(v) if n > 1 else [v])
    return row
