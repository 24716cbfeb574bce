// The secmpc extension: starts `secmpc lsp` (the path is the `secmpc.path` setting) as the
// language server for .seq files; highlighting comes from syntaxes/seq.tmLanguage.json.
'use strict';

const vscode = require('vscode');
const { LanguageClient } = require('vscode-languageclient/node');

/** @type {LanguageClient | undefined} */
let client;

function createClient() {
  const command = vscode.workspace.getConfiguration('secmpc').get('path') || 'secmpc';
  const serverOptions = { command, args: ['lsp'] };
  const clientOptions = {
    documentSelector: [
      { scheme: 'file', language: 'seq' },
      { scheme: 'untitled', language: 'seq' },
    ],
  };
  return new LanguageClient('secmpc', 'secmpc', serverOptions, clientOptions);
}

async function restart() {
  if (client) {
    await client.stop();
  }
  client = createClient();
  await client.start();
}

/** @param {vscode.ExtensionContext} context */
async function activate(context) {
  context.subscriptions.push(
    vscode.commands.registerCommand('secmpc.restartServer', restart),
    vscode.workspace.onDidChangeConfiguration((e) => {
      if (e.affectsConfiguration('secmpc.path')) {
        restart();
      }
    }),
  );
  try {
    await restart();
  } catch (err) {
    vscode.window.showErrorMessage(
      `secmpc: cannot start \`${vscode.workspace.getConfiguration('secmpc').get('path')} lsp\` (${err}). ` +
        'Set `secmpc.path` to the secmpc executable.',
    );
  }
}

function deactivate() {
  return client ? client.stop() : undefined;
}

module.exports = { activate, deactivate };
