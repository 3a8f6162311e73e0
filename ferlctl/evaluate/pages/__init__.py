"""The presentation layer every ferlctl page is built from: the page shell and its content policy
(:mod:`.shell`), figures as embedded PNGs and the colour map (:mod:`.figures`), tables and inline markup
(:mod:`.markup`), number formatting (:mod:`.numbers`), and the writers of pages and report.json +
report.html pairs (:mod:`.output`). Pages only render numbers computed elsewhere.
"""
