"""``headd web``: a page for bringing up a head, served by a Zenoh client of the daemon
(so it obeys the bus's access control and may run on another machine).

:mod:`~headd.web.geometry` turns a clicked pixel into a direction with the head model, the
calibration and the joints of that image; :mod:`~headd.web.hub` keeps the newest of what
the page shows and sends it to each page at its own pace; :mod:`~headd.web.access` says
who may use the page (its host names, the websocket's origin, the login);
:mod:`~headd.web.commands` takes a page's commands (the stop on a line of its own, the
others bounded in flight); :mod:`~headd.web.server` is the aiohttp application (the
page, its websocket, its bounds) and its bridge to the bus. The page itself is one HTML
file and one plain JavaScript file (``static/``), with no build step.
"""
