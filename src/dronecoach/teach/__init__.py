"""Live teaching: a person advises a learning drone from a browser page (`dronecoach teach`).

`session` is the live learner (Algorithm 1, paced, advised by a person) and the saved session;
`listen` turns a push-to-talk recording into advice; `server` is the web app; `report` writes
the session's report.md. fastapi and uvicorn are imported only by `server`.
"""
