"""The operator console: a local web page to sketch inputs, watch a live mission and replay recordings.

``missionlog console`` serves it (Starlette + uvicorn, WebSockets); see docs/console.md.
:mod:`.session` holds what the page shows, :mod:`.app` the HTTP API, :mod:`.server` the serving.
"""
