"""kinds: one module per map kind, each declaring its `maps.kind.MapKind` as ``KIND``.

`bakecli.maps` finds every module here; adding a map kind is adding a module (and its
test, and its page in docs/maps/).
"""
