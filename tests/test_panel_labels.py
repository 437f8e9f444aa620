"""The UI names a garment's panels in words (app.panel_labels)."""


def test_panel_labels_read_as_words():
    from app.panel_labels import panel_label
    assert panel_label("lbsleeve") == "left sleeve, back"
    assert panel_label("rfsleeve") == "right sleeve, front"
    assert panel_label("rf_sleeve") == "right sleeve, front"
    assert panel_label("front") == "front" and panel_label("back") == "back"
    assert panel_label("skirt_back_2") == "skirt back 2"
    assert panel_label("lsleeve") == "left sleeve"
    assert panel_label("LeftCuff") == "left cuff"
    assert panel_label("") == ""
