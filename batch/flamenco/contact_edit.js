// SPDX-License-Identifier: GPL-3.0-or-later
//
// ContactEdit batch jobs as a Flamenco 3 custom job type.
//
// Install: copy this file into the `scripts/` folder next to the
// flamenco-manager executable and restart the Manager; the job type
// "ContactEdit Batch" appears for submission.  The Workers need a Blender
// (the `{blender}` variable) with the ContactEdit extension installed and
// enabled, and the `blender` task type.
//
// The job's `manifest` setting holds the same JSON manifest as
// `python -m batch MANIFEST.json` reads (docs/batch.md): "jobs" one by one
// and/or "matrix" entries (files x runs).  Each manifest job becomes one
// command
//     {blender} {blenderArgs} --command contact_edit <sub> FILE.blend <args...> --out RESULTS/<id>.json
// and `chunk_size` jobs share one Flamenco task.  Relative .blend paths are
// relative to `base_dir`.  Each job's JSON envelope lands in `results_dir`;
// `python -m batch.gather MANIFEST.json RESULTS_DIR --out results.json` gathers them.
//
// Tested against a stand-in of the Manager's job-authoring API with Node
// (tests/unit/flamenco_stand_in.js); the Manager itself was not run.

const JOB_TYPE = {
    label: "ContactEdit Batch",
    description: "Run a manifest of contact_edit sub-commands (solve, report, check, ...) on .blend files",
    settings: [
        { key: "manifest", type: "string", required: true,
          description: "The batch manifest as JSON text (the content of MANIFEST.json)" },
        { key: "base_dir", type: "string", subtype: "dir_path", default: "",
          description: "Folder that relative .blend paths of the manifest start from" },
        { key: "results_dir", type: "string", subtype: "dir_path", required: true,
          description: "Folder for the JSON result of every manifest job (<id>.json)" },
        { key: "chunk_size", type: "int32", default: 1,
          description: "Manifest jobs per Flamenco task" },
        { key: "blender_cmd", type: "string", default: "{blender}", visible: false },
        { key: "blender_args", type: "string", default: "{blenderArgs}", visible: false },
    ],
};

const SCHEMA = 1;
const COMMAND_RE = /^[a-z][a-z0-9_-]*$/;

function compileJob(job) {
    const settings = job.settings;
    const chunk = Math.max(1, parseInt(settings.chunk_size || 1, 10));
    const jobs = expandManifest(parseManifest(settings.manifest), settings.base_dir || "");
    const tasks = [];
    for (let start = 0; start < jobs.length; start += chunk) {
        const part = jobs.slice(start, start + chunk);
        const name = part.length === 1 ? `contact_edit-${part[0].id}`
                                       : `contact_edit-${start + 1}-${start + part.length}`;
        const task = author.Task(name, "blender");
        for (const j of part) {
            task.addCommand(author.Command("blender-render", {
                exe: settings.blender_cmd || "{blender}",
                exeArgs: settings.blender_args || "{blenderArgs}",
                argsBefore: ["--command", "contact_edit", j.command],
                blendfile: j.file,
                args: j.args.concat(["--out", path.join(settings.results_dir, safeName(j.id) + ".json")]),
            }));
        }
        tasks.push(task);
    }
    for (const t of tasks) {
        job.addTask(t);
    }
}

function parseManifest(text) {
    let m;
    try {
        m = JSON.parse(text);
    } catch (e) {
        throw `manifest: not valid JSON (${e})`;
    }
    if (m === null || typeof m !== "object" || Array.isArray(m)) {
        throw "manifest: must be a JSON object with a \"jobs\" or \"matrix\" list";
    }
    const schema = m.schema === undefined ? SCHEMA : m.schema;
    if (schema !== SCHEMA) {
        throw `manifest: schema ${schema} is not supported (this job type reads ${SCHEMA})`;
    }
    return m;
}

// The manifest's jobs in order ({id, command, file, args}), as batch/manifest.py expands them.
function expandManifest(m, baseDir) {
    const base = m.base ? joinPath(baseDir, m.base) : baseDir;
    const defaults = m.defaults || {};
    const defaultArgs = checkArgs(defaults.args || [], "\"defaults\"");
    const raw = [];
    (m.jobs || []).forEach(function (j, i) {
        const where = `job ${i + 1}` + (j && j.id ? ` (${j.id})` : "");
        raw.push({ where: where, id: j.id, file: j.file, command: j.command, args: j.args || [] });
    });
    (m.matrix || []).forEach(function (entry, i) {
        const where = `matrix entry ${i + 1}`;
        if (!entry || !Array.isArray(entry.files) || !Array.isArray(entry.runs) ||
            !entry.files.length || !entry.runs.length) {
            throw `${where}: must be {"files": [...], "runs": [{"command": ...}, ...]} with both non-empty`;
        }
        entry.runs.forEach(function (run, k) {
            for (const f of entry.files) {
                raw.push({ where: `${where}, run ${k + 1}, file ${f}`,
                           id: run.id !== undefined ? `${stem(f)}:${run.id}` : undefined,
                           file: f, command: run.command, args: run.args || [] });
            }
        });
    });
    if (!raw.length) {
        throw "the manifest has no jobs: give a \"jobs\" list or a \"matrix\"";
    }
    const seen = {};
    return raw.map(function (r) {
        if (typeof r.command !== "string" || !COMMAND_RE.test(r.command)) {
            throw `${r.where}: "command" must be a contact_edit sub-command name such as "solve"`;
        }
        if (typeof r.file !== "string" || !/\.blend$/i.test(r.file)) {
            throw `${r.where}: "file" must be the path of a .blend file (Flamenco tasks open a file)`;
        }
        let id = r.id;
        if (id === undefined) {
            const b = `${stem(r.file)}:${r.command}`;
            id = b;
            let n = 0;
            while (Object.prototype.hasOwnProperty.call(seen, id)) {
                n += 1;
                id = `${b}:${n}`;
            }
        } else if (Object.prototype.hasOwnProperty.call(seen, id)) {
            throw `${r.where}: the id ${id} is used twice`;
        }
        seen[id] = true;
        return { id: id, command: r.command, file: isAbsolute(r.file) ? r.file : joinPath(base, r.file),
                 args: defaultArgs.concat(checkArgs(r.args, r.where)) };
    });
}

function checkArgs(args, where) {
    if (!Array.isArray(args)) {
        throw `${where}: "args" must be a list like ["--method", "LM"]`;
    }
    return args.map(function (a) {
        if (typeof a !== "string" && typeof a !== "number") {
            throw `${where}: every argument must be a string or a number`;
        }
        const s = String(a);
        if (s === "--out" || s.indexOf("--out=") === 0) {
            throw `${where}: leave out "--out": the job type writes each result into results_dir`;
        }
        return s;
    });
}

function stem(p) {
    const b = String(p).split(/[\\/]/).pop();
    const dot = b.lastIndexOf(".");
    return dot > 0 ? b.slice(0, dot) : b;
}

function isAbsolute(p) {
    return /^([\\/]|[A-Za-z]:[\\/])/.test(p);
}

function joinPath(a, b) {
    return a ? path.join(a, b) : b;
}

function safeName(id) {
    return String(id).replace(/[^A-Za-z0-9._-]/g, "_");
}
