"""The planning service: ``mdpp serve`` (an HTTP API for plan jobs and a web page on top).

Nothing here is imported by the other commands: FastAPI, uvicorn and pydantic load only in
``mdpp serve`` (and in the processes it starts).

Modules
-------
command
    ``mdpp serve``'s arguments and its start (checks, then uvicorn).
app
    The FastAPI application: the routes of the contract (``DESIGN.md``, "Planning service").
models
    The pydantic models of every request and response (the OpenAPI schema at ``/docs``).
store
    The job and map records in SQLite (``DATA/jobs.sqlite``, WAL).
pool
    The worker processes (or a Dask cluster) that run the jobs, progress, cancel, wall limit.
jobs
    What a worker does with one job: read the instance, solve, write the files.
instances
    Instances from request bodies: uploaded maps by id, no path reaches the file system.
maps
    Uploaded ROS maps (YAML + image), checked by the CLI's reader.
"""
