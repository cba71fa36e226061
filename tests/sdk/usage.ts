// The scenario of scenario.py, shortened, through the typescript-fetch client
// that tests/sdk/run.sh generates: it is type-checked with tsc --strict
// against the generated code (a method that returned `string` for a picture,
// or lost a field, fails here), then run with node against the live server.
//
// run.sh copies this file beside the generated index.ts.

import { readFileSync } from 'fs';
import * as path from 'path';
import {
  Configuration, MotionsApi, TasksApi, QueriesApi, TemplatesApi, PicturesApi, SkeletonsApi,
  TaskState, Task, QueryBody, Segment,
} from './index';

const url = process.env.RELMO_URL!;
const data = process.env.RELMO_DATA_DIR!;
const hdm = path.join(data, 'hdm05');
const hops = [1, 2].map((n) => path.join(hdm, `hopBothLegs1hops/HDM_bd_hopBothLegs1hops_00${n}_120.amc`));

function check(ok: boolean, what: string): void {
  if (!ok) throw new Error(`typescript scenario: ${what}`);
}

/** A file part with its name (the server tells the format by the extension). */
const file = (p: string): File => new File([readFileSync(p)], path.basename(p));

async function waitFor(tasks: TasksApi, task: Task): Promise<Task> {
  const until = Date.now() + 60_000;
  while (task.state === TaskState.Enqueued || task.state === TaskState.Processing) {
    check(Date.now() < until, `task ${task.id} still ${task.state}`);
    await new Promise((r) => setTimeout(r, 50));
    task = await tasks.getTask({ id: task.id });
  }
  check(task.state === TaskState.Succeeded, `task ${task.id}: ${task.state}`);
  return task;
}

async function main(): Promise<void> {
  const config = new Configuration({ basePath: url });
  const motions = new MotionsApi(config);
  const tasks = new TasksApi(config);
  const templates = new TemplatesApi(config);
  const pictures = new PicturesApi(config);

  const task = await motions.uploadMotions({
    motion: hops.map(file), skeleton: file(path.join(hdm, 'HDM_bd.asf')), label: 'hop',
  });
  const ids: string[] = (await waitFor(tasks, task)).motionIds;
  check(ids.length === 2, `stored ${ids}`);
  const page = await motions.listMotions({ label: 'hop' });
  check(page.total === 2, `listed ${page.total}`);
  const skeletons = await new SkeletonsApi(config).listSkeletons({});
  check(skeletons.total === 1 && skeletons.results[0].nMotions === 2, `skeletons ${JSON.stringify(skeletons)}`);
  check((await tasks.listTasks({ limit: 1 })).results[0].id === task.id, 'the newest task first');
  const renamed = await motions.updateMotion({ id: ids[1], motionPatch: { name: 'second hop' } });
  check(renamed.name === 'second hop' && renamed.label === 'hop', `renamed ${renamed.name}`);
  const lower: Segment[] = (await motions.getSegments({ id: ids[0] })).subIndices[1].segments;
  check(lower[0].startFrame === 0 && lower[0].startFrame30 === 0 && lower[0].endS > 0, `segment ${JSON.stringify(lower[0])}`);

  const queryBody: QueryBody = { example: { motionId: ids[0], fromS: 0, toS: 0.5 }, bodyPart: 'legs' };
  const result = await new QueriesApi(config).runQuery({ queryBody });
  check(result.hits.some((h) => h.motionId === ids[0]), 'the query finds its example');

  const t = await templates.learnTemplate({ learnBody: { name: 'hop', examples: ids.map((motionId) => ({ motionId })) } });
  const ann = await templates.annotateMotion({ annotateBody: { motionId: ids[1] } });
  check(ann.hits.some((h) => h.label === 'hop'), 'the annotation has a hop');
  const ranking = (await templates.classifyMotion({ classifyBody: { motionId: ids[1] } })).ranking;
  check(ranking[0].label === 'hop', `classified as ${ranking[0].label}`);
  const got = await templates.retrieveTemplateHits({ id: t.id, retrieveBody: { tau: 0.1 } });
  check(got.hits.length > 0, 'retrieval finds hits');
  check((await templates.listTemplates({})).results[0].id === t.id, 'the template is listed');

  const png: Blob = await pictures.renderFeatureMatrixPng({ id: ids[0], rate: '30' });
  const magic = new Uint8Array(await png.arrayBuffer()).slice(0, 4);
  check(magic.join() === '137,80,78,71', `a PNG: ${magic}`);
  const svg: Blob = await pictures.renderQueryHitsSvg({ queryBody });
  check((await svg.text()).includes('<svg'), 'an SVG');

  await templates.deleteTemplate({ id: t.id });
  for (const id of ids) await motions.deleteMotion({ id });
  check((await motions.listMotions({})).total === 0, 'all deleted');
  console.log('typescript scenario: passed');
}

main().catch((e: unknown) => { console.error(e); process.exit(1); });
