"""What a user knows: sticker descriptions and the scene-file format with its validation.

A ``StickerSpec`` is the nominal sticker (shape, size, strength, face); nothing here is
the truth of a simulated rig except the scene file's ``imperfection`` tables, which only
``magsticker.sim`` reads.
"""
