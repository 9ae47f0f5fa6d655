"""Planning workers that scale out through the broker: ``fm2gcs worker`` takes plan jobs from an MQTT 5
shared subscription (``$share/<group>/fm2gcs/<fleet>/plan-jobs``), so the broker hands each job to one
worker of the group, on this machine or another; more workers add planning capacity.

No job is lost to a worker killed mid-plan: the service (the requester) sends a job again, with the same
job id, when no result has come within ``retry_s``, and keeps the first result of each id (a plan has no
side effect, so a late duplicate is dropped and counted, never flown twice).
"""

from __future__ import annotations

import asyncio
import json
import logging
import multiprocessing as mp
import os
import socket
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import aiomqtt

from gcs.service.config import BrokerConfig
from gcs.service.planning import plan_job
from gcs.service.topics import Topics
from planner.cycle_workers import end_with_parent
from gcs.protocol.tasks import cancels_asked, kept_cancel, raise_if_cancelled_since

logger = logging.getLogger(__name__)


def jobs_topic(topics: Topics) -> str:
    """Where the service puts plan jobs (QoS 1)."""
    return f"{topics.base}/plan-jobs"


def results_topic(topics: Topics, job_id: str) -> str:
    """Where a worker puts a job's result (QoS 1)."""
    return f"{topics.base}/plan-results/{job_id}"


def shared_jobs_topic(topics: Topics, group: str) -> str:
    """A worker group's shared subscription to the jobs."""
    return f"$share/{group}/{jobs_topic(topics)}"


@dataclass(frozen=True)
class WorkerConfig:
    """One worker: its fleet, group, broker, and planning processes."""

    fleet: str
    group: str = "planners"
    broker: BrokerConfig = BrokerConfig()
    processes: int = 1
    name: str = ""

    def worker_name(self) -> str:
        """How results name the worker that made them."""
        return self.name or f"{socket.gethostname()}-{os.getpid()}"


async def run_worker(cfg: WorkerConfig) -> None:
    """Take jobs until cancelled; reconnect with back-off through broker outages."""
    topics = Topics(cfg.fleet)
    name = cfg.worker_name()
    # the planners end with this process, even killed outright (planner.cycle_workers.end_with_parent)
    pool = ProcessPoolExecutor(cfg.processes, mp_context=mp.get_context("spawn"), initializer=end_with_parent,
                               initargs=(os.getpid(),))
    slots = asyncio.Semaphore(cfg.processes)
    delay = 0.5
    try:
        while True:
            base = cancels_asked()
            try:
                async with aiomqtt.Client(cfg.broker.host, cfg.broker.port, identifier=f"fm2gcs-worker-{name}",
                                          timeout=5, protocol=aiomqtt.ProtocolVersion.V5,
                                          **cfg.broker.client_options()) as client:
                    await kept_cancel(client.subscribe(shared_jobs_topic(topics, cfg.group), qos=1), base)
                    logger.info("worker %s taking plan jobs of fleet %r in group %r", name, cfg.fleet, cfg.group)
                    delay = 0.5
                    async with asyncio.TaskGroup() as tg:
                        async for message in client.messages:
                            await slots.acquire()  # no more jobs taken than processes to plan them
                            tg.create_task(_one_job(client, pool, slots, topics, name, message.payload))
            except* aiomqtt.MqttError as eg:
                raise_if_cancelled_since(base)  # the worker's end, as aiomqtt's calls may report it: not an outage
                logger.warning("worker %s: broker %s:%d: %s; again in %.1f s", name, cfg.broker.host, cfg.broker.port,
                               eg.exceptions[0], delay)
            await asyncio.sleep(delay)
            delay = min(delay * 2, 10.0)
    finally:
        pool.shutdown(wait=False, cancel_futures=True)


async def _one_job(client, pool, slots, topics: Topics, name: str, payload) -> None:
    try:
        job = json.loads(payload)
        job_id, request = str(job["job"])[:64], dict(job["request"])
    except (ValueError, KeyError, TypeError):
        logger.warning("worker %s: a plan job that is not one, dropped", name)
        slots.release()
        return
    try:
        logger.info("worker %s: planning job %s", name, job_id)
        out = await asyncio.get_running_loop().run_in_executor(pool, plan_job, request)
    except Exception as e:  # the planning process died: say so, the service may send the job again
        logger.exception("worker %s: job %s failed", name, job_id)
        out = {"error": f"the planning process failed: {type(e).__name__}"}
    finally:
        slots.release()
    await client.publish(results_topic(topics, job_id), json.dumps({"job": job_id, "worker": name, **out}), qos=1)
