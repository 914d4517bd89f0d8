"""``mpcteleop drive``: a browser cockpit that puts a human hand in the 1 kHz loop.

- :mod:`.coupling`: the virtual haptic handle, an operator whose hand force is a spring-damper
  between the page's cursor and the simulated master handle;
- :mod:`.schema`: the messages a page may send, validated before anything uses them;
- :mod:`.pacing`: the wall clock the loop keeps (simulated time never ahead of real time);
- :mod:`.session`: the simulation thread, its controls (reset, pause, switch, record) and frames;
- :mod:`.recording`: a stopped recording written by a worker process, beside the loop;
- :mod:`.hosts`: the Host names the server answers, from the addresses it is bound to;
- :mod:`.server`: the Starlette app (page, WebSocket, Origin and Host checks, who drives)
  under uvicorn;
- ``static/``: the page (plain HTML, JS and canvas); ``link.js``, its Web Worker, owns the
  WebSocket and the handle's cursor (keys, spring return, 50 Hz input).

It needs the ``cockpit`` extra (``pip install 'mpcteleop[cockpit]'``).
"""
