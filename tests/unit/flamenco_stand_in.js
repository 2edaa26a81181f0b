// SPDX-License-Identifier: GPL-3.0-or-later
//
// A small stand-in for Flamenco Manager's job-authoring API, to compile a
// custom job type with Node where the Manager is not installed:
//
//     node flamenco_stand_in.js JOB_TYPE.js SETTINGS.json
//
// Like the Manager, it evaluates the script with the globals `author`
// (Task, Command), `path` (join, dirname, basename, stem) and `print`,
// checks the submitted settings against the script's JOB_TYPE (required
// keys, types; defaults filled in), calls compileJob(job) and prints the
// authored tasks as JSON: {label, settings, tasks: [{name, type, commands:
// [{name, parameters}], dependencies: [task names]}]}.  A compile error
// (a thrown string or Error) is printed on stderr, exit code 1.
"use strict";
const fs = require("fs");
const nodePath = require("path");
const vm = require("vm");

function authorApi() {
    return {
        Task(name, type) {
            if (typeof name !== "string" || !name) throw new Error("author.Task: a name is required");
            if (typeof type !== "string" || !type) throw new Error(`author.Task(${name}): a task type is required`);
            const t = { name, type, commands: [], dependencies: [] };
            t.addCommand = (c) => { t.commands.push(c); };
            t.addDependency = (d) => { t.dependencies.push(d); };
            return t;
        },
        Command(name, parameters) {
            if (typeof name !== "string" || !name) throw new Error("author.Command: a command name is required");
            return { name, parameters: parameters || {} };
        },
    };
}

const pathApi = {
    join: (...parts) => nodePath.posix.join(...parts),
    dirname: (p) => nodePath.posix.dirname(p),
    basename: (p) => nodePath.posix.basename(p),
    stem: (p) => nodePath.posix.parse(p).name,
};

const TYPES = {
    string: (v) => typeof v === "string",
    int32: (v) => Number.isInteger(v),
    float: (v) => typeof v === "number",
    bool: (v) => typeof v === "boolean",
};

function checkedSettings(jobType, given) {
    const out = {};
    for (const s of jobType.settings) {
        let v = Object.prototype.hasOwnProperty.call(given, s.key) ? given[s.key] : s.default;
        if (s.required && (v === undefined || v === "")) throw new Error(`setting ${s.key} is required`);
        if (v !== undefined && !TYPES[s.type](v)) throw new Error(`setting ${s.key} must be of type ${s.type}`);
        if (v !== undefined) out[s.key] = v;
    }
    for (const k of Object.keys(given)) {
        if (!jobType.settings.some((s) => s.key === k)) throw new Error(`unknown setting ${k}`);
    }
    return out;
}

function main(argv) {
    const [script, settingsFile] = argv;
    const ctx = { author: authorApi(), path: pathApi, print: (...a) => process.stderr.write(a.join(" ") + "\n") };
    vm.createContext(ctx);
    vm.runInContext(fs.readFileSync(script, "utf8") + "\n;this.JOB_TYPE = JOB_TYPE; this.compileJob = compileJob;",
                    ctx, { filename: script });
    const jobType = ctx.JOB_TYPE;
    if (!jobType || typeof jobType.label !== "string" || !Array.isArray(jobType.settings)) {
        throw new Error("the script defines no JOB_TYPE {label, settings}");
    }
    const job = { name: "stand-in job", settings: checkedSettings(jobType, JSON.parse(fs.readFileSync(settingsFile, "utf8"))),
                  metadata: {}, tasks: [] };
    job.addTask = (t) => { job.tasks.push(t); };
    ctx.compileJob(job);
    const names = new Set(job.tasks.map((t) => t.name));
    if (names.size !== job.tasks.length) throw new Error("task names are not unique");
    const tasks = job.tasks.map((t) => ({
        name: t.name, type: t.type, commands: t.commands,
        dependencies: t.dependencies.map((d) => d.name),
    }));
    process.stdout.write(JSON.stringify({ label: jobType.label, settings: jobType.settings, tasks }, null, 1));
}

try {
    main(process.argv.slice(2));
} catch (e) {
    process.stderr.write(`compile error: ${e && e.message ? e.message : e}\n`);
    process.exit(1);
}
