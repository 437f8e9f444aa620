// Validates one .glb or .gltf with the Khronos glTF-Validator (npm gltf-validator, installed by .ci/setup.sh
// into .tools/) and prints its report as JSON on stdout: issues.numErrors, numWarnings and the messages.
// Usage: node tests/tools/validate_gltf.js FILE
const fs = require("fs");
const path = require("path");
const validator = require(path.resolve(__dirname, "../../.tools/node_modules/gltf-validator"));

const file = process.argv[2];
const bytes = new Uint8Array(fs.readFileSync(file));
validator.validateBytes(bytes, {
    uri: path.basename(file),
    maxIssues: 100,
    externalResourceFunction: (uri) => new Promise((resolve, reject) => {
        fs.readFile(path.resolve(path.dirname(file), decodeURIComponent(uri)),
                    (err, data) => err ? reject(err.toString()) : resolve(new Uint8Array(data)));
    }),
}).then((report) => {
    process.stdout.write(JSON.stringify(report));
}).catch((error) => {
    process.stderr.write(String(error) + "\n");
    process.exit(2);
});
