"""Hostile metadata is shown as text by the viewer and the site index: no markup, no script runs."""

from __future__ import annotations

import pytest

from publish.site import publish_bundle

pytestmark = pytest.mark.browser

HOSTILE = {
    "title": '<script>window.__pwned = "title"</script>Stater',
    "object": '<img src=x onerror="window.__pwned=\'object\';alert(1)">',
    "institution": "\"Quotes\" & 'apostrophes' </dd><b>bold</b>",
    "licence": "<svg onload=alert(2)>",
    "capture_date": '2024-01-01"><script>alert(4)</script>',
    "credit": "</title><iframe src=javascript:alert(5)>",
}

NO_INJECTION = """() => ({
    pwned: window.__pwned === undefined ? null : window.__pwned,
    scripts: document.querySelectorAll('script').length,
    foreign: document.querySelectorAll('b, iframe, img, svg image, svg script').length,
})"""


@pytest.fixture(scope="module")
def hostile(bundle_factory, site):
    folder, url = site
    publish_bundle(bundle_factory("ptm", "rgb", 9), folder, "hostile", metadata=HOSTILE)
    return url


def test_viewer_shows_hostile_metadata_as_text(hostile, page, goto_viewer):
    goto_viewer(page, f"{hostile}hostile/index.html", query="")
    page.click("#rti-info-button")
    page.wait_for_timeout(300)  # give an injected onerror/onload the chance to fire
    state = page.evaluate(NO_INJECTION)
    assert state == {"pwned": None, "scripts": 1, "foreign": 0}, state
    assert page.dialogs == []
    title = page.locator("#rti-title")
    assert title.text_content() == HOSTILE["title"]
    assert page.evaluate("document.getElementById('rti-title').children.length") == 0
    assert page.title() == HOSTILE["title"] + " — relightable image"
    tags = page.evaluate("[...document.querySelectorAll('#rti-meta *')].map(e => e.tagName)")
    assert set(tags) == {"DT", "DD"}
    values = dict(zip(page.locator("#rti-meta dt").all_text_contents(), page.locator("#rti-meta dd").all_text_contents()))
    assert values == {
        "Object": HOSTILE["object"], "Institution": HOSTILE["institution"], "Captured": HOSTILE["capture_date"],
        "Licence": HOSTILE["licence"], "Credit": HOSTILE["credit"],
    }
    assert page.locator("#rti-subtitle").text_content() == f"{HOSTILE['object']} · {HOSTILE['institution']}"


def test_site_index_escapes_hostile_metadata(hostile, page):
    page.goto(hostile + "index.html")
    page.wait_for_timeout(300)
    state = page.evaluate("""() => ({
        pwned: window.__pwned === undefined ? null : window.__pwned,
        scripts: document.querySelectorAll('script').length,
        foreign: document.querySelectorAll('b, iframe, svg').length,
        handlers: [...document.querySelectorAll('*')].filter(e => [...e.attributes].some(a => a.name.startsWith('on'))).length,
        images: [...document.images].map(i => i.getAttribute('src')),
    })""")
    assert page.dialogs == []
    assert {k: state[k] for k in ("pwned", "scripts", "foreign", "handlers")} == {
        "pwned": None, "scripts": 0, "foreign": 0, "handlers": 0}
    assert all(src.endswith("/thumbnail.jpg") for src in state["images"])
    card = page.locator('a[href="hostile/"]')
    assert card.locator(".title").text_content() == HOSTILE["title"]
    assert card.locator(".meta").text_content() == f"{HOSTILE['object']} · {HOSTILE['institution']}"
    # The thumbnail really is an image the page shows.
    assert page.evaluate("[...document.images].find(i => i.src.endsWith('hostile/thumbnail.jpg')).naturalWidth") > 0
